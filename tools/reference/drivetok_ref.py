"""PyTorch reference of the DriveTok fp32 tokenizer, written from docs/model.md (cited as §n).

Plain torch.nn.functional ops, float32; geometry and positional features in float64 (§3, §4).
Entry points:
    preset_config(name)                  config dict for tiny / ecu / paper (table "Presets")
    config_from_metadata(meta)           config from a weights file's __metadata__["config"]
    weight_shapes(cfg)                   {name: shape} of every weight (§1, §2, §4, §5)
    check_weights(weights, cfg)          raises ValueError on a missing / misshaped tensor
    load_rig(path_or_dict, cfg)          rig JSON -> list of cameras (validated)
    compute_geometry(cfg, cams)          lidar2img, ref_cam, visible_any, count (§3)
    drop_cameras(geom, camera_valid)     the same with the cameras of a frame's missing bits removed
    forward(weights, cfg, geom, images)  -> {stage name: tensor}, names/layouts of "Stage outputs"
"""
import json
import math

import numpy as np
import torch
import torch.nn.functional as F

from msda_mmcv import multi_scale_deformable_attn_pytorch

LN_EPS = 1e-5      # §1, §4: every LayerNorm
DEPTH_EPS = 1e-5   # §3: depth clamp and visibility threshold

CONFIG_KEYS = ("preset", "n_cams", "img_h", "img_w", "vit_patch", "vit_dim", "vit_depth",
               "vit_heads", "vit_mlp", "vit_out_idx", "c_bev", "bev_h", "bev_w", "enc_layers",
               "ffn_dim", "tok_patch", "c_tok", "sa_heads", "sa_points", "ca_heads", "ca_levels",
               "ca_points", "z_anchors", "pc_range", "pos_freqs", "vit_kind", "vit_registers",
               "vit_rope_theta", "vit_ln_eps")

# The image-encoder keys (§1, docs/formats.md): optional in a config, defaulting by vit_kind.
ENCODER_DEFAULTS = {
    "dinov3": {"vit_kind": "dinov3", "vit_registers": 4, "vit_rope_theta": 100.0, "vit_ln_eps": 1e-5},
    "learned_pos": {"vit_kind": "learned_pos", "vit_registers": 0, "vit_rope_theta": 0.0, "vit_ln_eps": 1e-6},
}

# ---------------------------------------------------------------------------------------------
# Config


def preset_config(name):
    """The config dict of a preset, from the "Presets" table of docs/model.md."""
    table = {  # img_h, img_w, d, depth, heads, C, bev, enc_layers, p, c_tok
        "tiny": (64, 176, 64, 4, 2, 64, 64, 1, 2, 128),
        "ecu": (256, 704, 384, 12, 6, 256, 128, 3, 4, 384),
        "paper": (256, 704, 768, 12, 12, 256, 128, 6, 4, 768),
    }
    if name not in table:
        raise ValueError(f"unknown preset {name!r} (known: {', '.join(table)})")
    img_h, img_w, d, depth, heads, c, bev, layers, p, c_tok = table[name]
    return {
        "preset": name, "n_cams": 6, "img_h": img_h, "img_w": img_w, "vit_patch": 16,
        "vit_dim": d, "vit_depth": depth, "vit_heads": heads, "vit_mlp": 4 * d,
        "vit_out_idx": [depth // 3 - 1, 2 * depth // 3 - 1, depth - 1],
        "c_bev": c, "bev_h": bev, "bev_w": bev, "enc_layers": layers, "ffn_dim": 2 * c,
        "tok_patch": p, "c_tok": c_tok, "sa_heads": 8, "sa_points": 4,
        "ca_heads": 8, "ca_levels": 4, "ca_points": 8, "z_anchors": 4,
        "pc_range": [-51.2, -51.2, -5.0, 51.2, 51.2, 3.0], "pos_freqs": 8,
        **ENCODER_DEFAULTS["dinov3"],
    }


def with_encoder_defaults(cfg):
    """cfg with the image-encoder keys its vit_kind leaves out filled in (a new dict)."""
    kind = cfg.get("vit_kind", "dinov3")
    if kind not in ENCODER_DEFAULTS:
        raise ValueError(f"config vit_kind = {kind!r} must be one of {', '.join(ENCODER_DEFAULTS)}")
    return {**ENCODER_DEFAULTS[kind], **cfg}


def validate_encoder(cfg):
    """§1: the image-encoder keys of a config (after with_encoder_defaults)."""
    r, theta, eps = cfg["vit_registers"], cfg["vit_rope_theta"], cfg["vit_ln_eps"]
    if not isinstance(r, int) or isinstance(r, bool) or not 0 <= r <= 16:
        raise ValueError(f"config vit_registers = {r!r} must be an integer 0..16")
    if not isinstance(eps, (int, float)) or not 0 < eps < 1e-2:
        raise ValueError(f"config vit_ln_eps = {eps!r} must be in (0, 0.01)")
    if cfg["vit_kind"] == "dinov3":
        if (cfg["vit_dim"] // cfg["vit_heads"]) % 4:
            raise ValueError("config: the ViT head dim must be a multiple of 4 for 2D RoPE (§1)")
        if not isinstance(theta, (int, float)) or not 1 < theta < 1e9:
            raise ValueError(f"config vit_rope_theta = {theta!r} must be in (1, 1e9)")
    elif r != 0 or theta != 0:
        raise ValueError("config: the learned-position encoder has no registers and vit_rope_theta 0")


def validate_config(cfg):
    """Raise ValueError unless cfg has every key and is consistent with docs/model.md."""
    missing = [k for k in CONFIG_KEYS if k not in cfg]
    if missing:
        raise ValueError(f"config is missing keys: {', '.join(missing)}")
    ints = [k for k in CONFIG_KEYS if k not in ("preset", "vit_out_idx", "pc_range", "vit_kind", "vit_registers",
                                                "vit_rope_theta", "vit_ln_eps")]
    for k in ints:
        if not isinstance(cfg[k], int) or isinstance(cfg[k], bool) or cfg[k] <= 0:
            raise ValueError(f"config {k} = {cfg[k]!r} must be a positive integer")
    oi = cfg["vit_out_idx"]
    if (not isinstance(oi, list) or len(oi) != 3
            or not all(isinstance(i, int) and 0 <= i < cfg["vit_depth"] for i in oi)):
        raise ValueError(f"config vit_out_idx = {oi!r} must be 3 block indices < vit_depth")
    pc = cfg["pc_range"]
    if not isinstance(pc, list) or len(pc) != 6 or not all(pc[i] < pc[i + 3] for i in range(3)):
        raise ValueError(f"config pc_range = {pc!r} must be [x0, y0, z0, x1, y1, z1] with x0 < x1 etc.")
    checks = [
        (cfg["img_h"] % cfg["vit_patch"] == 0 and cfg["img_w"] % cfg["vit_patch"] == 0,
         "img_h and img_w must be multiples of vit_patch"),
        (cfg["vit_patch"] == 16, "vit_patch must be 16 (§1)"),
        (cfg["vit_dim"] % cfg["vit_heads"] == 0, "vit_dim must be divisible by vit_heads"),
        (cfg["c_bev"] % cfg["sa_heads"] == 0 and cfg["c_bev"] % cfg["ca_heads"] == 0,
         "c_bev must be divisible by sa_heads and ca_heads"),
        (cfg["ca_levels"] == 4, "ca_levels must be 4 (the FPN has 4 levels, §2)"),
        (cfg["ca_points"] % cfg["z_anchors"] == 0, "ca_points must be a multiple of z_anchors"),
        (cfg["bev_h"] % cfg["tok_patch"] == 0 and cfg["bev_w"] % cfg["tok_patch"] == 0,
         "bev_h and bev_w must be multiples of tok_patch"),
        (cfg["bev_h"] // cfg["tok_patch"] == 32 and cfg["bev_w"] // cfg["tok_patch"] == 32,
         "bev / tok_patch must be 32 x 32 (§5)"),
        ((cfg["img_h"] // 16) // 2 >= 1 and (cfg["img_w"] // 16) // 2 >= 1,
         "the patch grid must be at least 2x2 (maxpool level, §2)"),
    ]
    for ok, msg in checks:
        if not ok:
            raise ValueError(f"config: {msg}")
    validate_encoder(cfg)


def config_from_metadata(meta):
    """Parse and validate __metadata__["config"] (a JSON string) of a weights file."""
    if "config" not in meta:
        raise ValueError('weights file has no __metadata__["config"]')
    try:
        cfg = json.loads(meta["config"])
    except json.JSONDecodeError as e:
        raise ValueError(f'__metadata__["config"] is not valid JSON: {e}') from None
    if not isinstance(cfg, dict):
        raise ValueError('__metadata__["config"] must be a JSON object')
    cfg = with_encoder_defaults(cfg)
    validate_config(cfg)
    return cfg


def derived(cfg):
    """Sizes that follow from the config (§ "Presets", §2)."""
    hp, wp = cfg["img_h"] // 16, cfg["img_w"] // 16
    levels = [(2 * hp, 2 * wp), (hp, wp), (hp // 2, wp // 2)]
    h2, w2 = levels[2]
    levels.append(((h2 - 1) // 2 + 1, (w2 - 1) // 2 + 1))  # stride-2 3x3 conv, padding 1
    return {"Hp": hp, "Wp": wp, "Np": hp * wp, "levels": levels, "N": cfg["bev_h"] * cfg["bev_w"]}


# ---------------------------------------------------------------------------------------------
# Weight names and shapes


def weight_shapes(cfg):
    """Every weight tensor of the model and its shape, in model.md's table order."""
    d, mlp, c, ffn = cfg["vit_dim"], cfg["vit_mlp"], cfg["c_bev"], cfg["ffn_dim"]
    np_ = derived(cfg)["Np"]
    dinov3 = cfg["vit_kind"] == "dinov3"
    s = {
        "img_backbone.patch_embed.proj.weight": [d, 3, 16, 16],
        "img_backbone.patch_embed.proj.bias": [d],
        "img_backbone.cls_token": [1, 1, d],
    }
    if dinov3 and cfg["vit_registers"] > 0:
        s["img_backbone.register_tokens"] = [1, cfg["vit_registers"], d]
    if not dinov3:
        s["img_backbone.pos_embed"] = [1, 1 + np_, d]
    for i in range(cfg["vit_depth"]):
        b = f"img_backbone.blocks.{i}."
        s.update({b + "norm1.weight": [d], b + "norm1.bias": [d],
                  b + "attn.qkv.weight": [3 * d, d], b + "attn.qkv.bias": [3 * d],
                  b + "attn.proj.weight": [d, d], b + "attn.proj.bias": [d]})
        if dinov3:
            s[b + "ls1.gamma"] = [d]
        s.update({b + "norm2.weight": [d], b + "norm2.bias": [d],
                  b + "mlp.fc1.weight": [mlp, d], b + "mlp.fc1.bias": [mlp],
                  b + "mlp.fc2.weight": [d, mlp], b + "mlp.fc2.bias": [d]})
        if dinov3:
            s[b + "ls2.gamma"] = [d]
    s["img_backbone.norm.weight"] = [d]
    s["img_backbone.norm.bias"] = [d]
    for l in range(3):
        s[f"img_neck.lateral_convs.{l}.conv.weight"] = [c, d, 1, 1]
        s[f"img_neck.lateral_convs.{l}.conv.bias"] = [c]
    for l in range(4):
        s[f"img_neck.fpn_convs.{l}.conv.weight"] = [c, c, 3, 3]
        s[f"img_neck.fpn_convs.{l}.conv.bias"] = [c]
    s.update({"bev_embedding.weight": [cfg["bev_h"] * cfg["bev_w"], c],
              "bev_pos_proj.weight": [c, 4 * cfg["pos_freqs"]], "bev_pos_proj.bias": [c],
              "transformer.cams_embeds": [cfg["n_cams"], c],
              "transformer.level_embeds": [cfg["ca_levels"], c]})
    sa = cfg["sa_heads"] * 1 * cfg["sa_points"]
    ca = cfg["ca_heads"] * cfg["ca_levels"] * cfg["ca_points"]
    for i in range(cfg["enc_layers"]):
        a0, a1 = f"encoder.layers.{i}.attentions.0.", f"encoder.layers.{i}.attentions.1."
        da = a1 + "deformable_attention."
        s.update({a0 + "sampling_offsets.weight": [sa * 2, c], a0 + "sampling_offsets.bias": [sa * 2],
                  a0 + "attention_weights.weight": [sa, c], a0 + "attention_weights.bias": [sa],
                  a0 + "value_proj.weight": [c, c], a0 + "value_proj.bias": [c],
                  a0 + "output_proj.weight": [c, c], a0 + "output_proj.bias": [c],
                  da + "sampling_offsets.weight": [ca * 2, c], da + "sampling_offsets.bias": [ca * 2],
                  da + "attention_weights.weight": [ca, c], da + "attention_weights.bias": [ca],
                  da + "value_proj.weight": [c, c], da + "value_proj.bias": [c],
                  a1 + "output_proj.weight": [c, c], a1 + "output_proj.bias": [c]})
        for k in range(3):
            s[f"encoder.layers.{i}.norms.{k}.weight"] = [c]
            s[f"encoder.layers.{i}.norms.{k}.bias"] = [c]
        f = f"encoder.layers.{i}.ffns.0.layers."
        s.update({f + "0.0.weight": [ffn, c], f + "0.0.bias": [ffn],
                  f + "1.weight": [c, ffn], f + "1.bias": [c]})
    p = cfg["tok_patch"]
    s["patchify.proj.weight"] = [cfg["c_tok"], c, p, p]
    s["patchify.proj.bias"] = [cfg["c_tok"]]
    return s


def check_shapes(weights, shapes, what="weights"):
    """Raise ValueError naming every tensor of `shapes` (name -> shape) that `weights` lacks
    or holds with another shape (extra tensors are ignored)."""
    errors = []
    for name, shape in shapes.items():
        if name not in weights:
            errors.append(f"missing tensor {name} (expected shape {shape})")
        elif list(weights[name].shape) != shape:
            errors.append(f"tensor {name} has shape {list(weights[name].shape)}, config needs {shape}")
    if errors:
        more = f" (and {len(errors) - 10} more)" if len(errors) > 10 else ""
        raise ValueError(f"{what} do not match the config:\n  " + "\n  ".join(errors[:10]) + more)


def check_weights(weights, cfg):
    """Raise ValueError naming every missing or misshaped weight (extra tensors are ignored)."""
    check_shapes(weights, weight_shapes(cfg))


# ---------------------------------------------------------------------------------------------
# Geometry (§3), float64 throughout, results stored as float32


def _vec(x, n, what):
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be {n} finite numbers, got {x!r}")
    return a


def load_rig(rig, cfg):
    """Parse a rig (path or already-loaded dict) into [{name, K (3x3 f64), t, q, image_size}]."""
    if not isinstance(rig, dict):
        with open(rig) as f:
            try:
                rig = json.load(f)
            except json.JSONDecodeError as e:
                raise ValueError(f"rig file is not valid JSON: {e}") from None
    cams = rig.get("cameras") if isinstance(rig, dict) else None
    if not isinstance(cams, list):
        raise ValueError('rig must be an object with a "cameras" list')
    if len(cams) != cfg["n_cams"]:
        raise ValueError(f"rig has {len(cams)} cameras, the model needs n_cams = {cfg['n_cams']}")
    out = []
    for i, cam in enumerate(cams):
        where = f"rig camera {i} ({cam.get('name', '?') if isinstance(cam, dict) else '?'})"
        if not isinstance(cam, dict):
            raise ValueError(f"{where}: not an object")
        for key in ("image_size", "K", "translation", "rotation"):
            if key not in cam:
                raise ValueError(f"{where}: missing {key!r}")
        size = _vec(cam["image_size"], 2, f"{where}: image_size [W, H]")
        if not np.all(size > 0):
            raise ValueError(f"{where}: image_size must be positive, got {cam['image_size']!r}")
        K = np.asarray(cam["K"], dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise ValueError(f"{where}: K must be a finite 3x3 matrix")
        q = _vec(cam["rotation"], 4, f"{where}: rotation [w, x, y, z]")
        qn = np.linalg.norm(q)
        if not qn > 1e-12:
            raise ValueError(f"{where}: rotation quaternion has zero norm")
        out.append({"name": cam.get("name", f"cam{i}"), "K": K, "image_size": size,
                    "t": _vec(cam["translation"], 3, f"{where}: translation"), "q": q / qn})
    return out


def quat_to_R(q):
    """§3: rotation matrix of the unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]],
                    dtype=np.float64)


def lidar2img(cam, cfg):
    """§3: K' (resized to the model input) padded to 4x4, times ego2cam = [R^T | -R^T t]."""
    W_r, H_r = cam["image_size"]
    K = np.diag([cfg["img_w"] / W_r, cfg["img_h"] / H_r, 1.0]) @ cam["K"]
    R = quat_to_R(cam["q"])
    ego2cam = np.eye(4)
    ego2cam[:3, :3] = R.T
    ego2cam[:3, 3] = -R.T @ cam["t"]
    K4 = np.eye(4)
    K4[:3, :3] = K
    return K4 @ ego2cam


def bev_cell_centres(cfg):
    """§3: metric (x, y) of every BEV cell, index n = h * bev_w + w, float64 [N] each."""
    pc, bh, bw = cfg["pc_range"], cfg["bev_h"], cfg["bev_w"]
    h, w = np.meshgrid(np.arange(bh, dtype=np.float64), np.arange(bw, dtype=np.float64), indexing="ij")
    x = pc[0] + (w + 0.5) / bw * (pc[3] - pc[0])
    y = pc[1] + (h + 0.5) / bh * (pc[4] - pc[1])
    return x.reshape(-1), y.reshape(-1)


def pillar_heights(cfg):
    """§3: BEVFormer's anchors, zs = linspace(0.5, H - 0.5, Z) / H scaled back over the z range
    (H = z1 - z0 in metres), i.e. z0 + linspace(0.5, H - 0.5, Z); float64 [Z]."""
    pc, Z = cfg["pc_range"], cfg["z_anchors"]
    H = pc[5] - pc[2]
    return pc[2] + np.linspace(0.5, H - 0.5, Z, dtype=np.float64)


def compute_geometry(cfg, cams):
    """§3. Returns float64 lidar2img [n_cams,4,4], float32 ref_cam [n_cams,N,Z,2] (u, v),
    bool vis [n_cams,N,Z], bool visible_any [n_cams,N], int64 count [N]."""
    pc, Z = cfg["pc_range"], cfg["z_anchors"]
    x, y = bev_cell_centres(cfg)
    z = pillar_heights(cfg)
    n = x.shape[0]
    pts = np.stack([np.repeat(x[:, None], Z, 1), np.repeat(y[:, None], Z, 1),
                    np.repeat(z[None, :], n, 0), np.ones((n, Z))], axis=-1)  # [N, Z, 4]
    l2i = np.stack([lidar2img(c, cfg) for c in cams])                       # [n_cams, 4, 4]
    p = np.einsum("cij,nzj->cnzi", l2i, pts)                                # [n_cams, N, Z, 4]
    depth = p[..., 2]
    u = p[..., 0] / np.maximum(depth, DEPTH_EPS) / cfg["img_w"]
    v = p[..., 1] / np.maximum(depth, DEPTH_EPS) / cfg["img_h"]
    vis = (depth > DEPTH_EPS) & (u > 0) & (u < 1) & (v > 0) & (v < 1)      # strict, as BEVFormer
    visible_any = vis.any(-1)
    return {"lidar2img": l2i, "ref_cam": np.stack([u, v], -1).astype(np.float32), "vis": vis,
            "visible_any": visible_any, "count": visible_any.sum(0).astype(np.int64)}


def drop_cameras(geom, camera_valid):
    """§4 for a frame that camera c did not deliver (bit c of camera_valid clear): c's visibility
    is removed, so no cell samples it, and count is recomputed over the cameras that remain.
    Returns a new geometry dict; lidar2img and ref_cam are unchanged."""
    n_cams = geom["visible_any"].shape[0]
    delivered = ((np.int64(camera_valid) >> np.arange(n_cams)) & 1) == 1           # [n_cams] bool
    visible_any = geom["visible_any"] & delivered[:, None]
    return {**geom, "vis": geom["vis"] & delivered[:, None, None], "visible_any": visible_any,
            "count": visible_any.sum(0).astype(np.int64)}


def bev_pos_features(cfg):
    """§4 positional encoding input: Fourier features of the cell centres, float64 -> f32 [N, 4F]."""
    pc, nf = cfg["pc_range"], cfg["pos_freqs"]
    x, y = bev_cell_centres(cfg)
    k = 2.0 ** np.arange(nf, dtype=np.float64)
    wx = 2 * math.pi * k / (pc[3] - pc[0])
    wy = 2 * math.pi * k / (pc[4] - pc[1])
    ax, ay = x[:, None] * wx, y[:, None] * wy
    return np.concatenate([np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)], 1).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Model (§1, §2, §4, §5), float32


def up_nearest(x, h_out, w_out):
    """§2: nearest upsampling with the integer rule src = (dst * in) div out. x: [n, C, H, W]."""
    h_in, w_in = x.shape[-2:]
    iy = (torch.arange(h_out) * h_in) // h_out
    ix = (torch.arange(w_out) * w_in) // w_out
    return x[:, :, iy][:, :, :, ix]


def rope_tables(cfg):
    """§1 RoPE of the patch grid: cos, sin float32 [Np, hd/2], angles in float64. Patch centres
    normalised to [-1, 1] per axis; frequencies theta^(-4j/hd); y frequencies, then x."""
    dv, hd = derived(cfg), cfg["vit_dim"] // cfg["vit_heads"]
    omega = cfg["vit_rope_theta"] ** (-4.0 * np.arange(hd // 4, dtype=np.float64) / hd)      # [hd/4]
    cy = 2.0 * (np.arange(dv["Hp"], dtype=np.float64) + 0.5) / dv["Hp"] - 1.0
    cx = 2.0 * (np.arange(dv["Wp"], dtype=np.float64) + 0.5) / dv["Wp"] - 1.0
    ay = np.broadcast_to((2 * math.pi * cy[:, None] * omega)[:, None, :], (dv["Hp"], dv["Wp"], hd // 4))
    ax = np.broadcast_to((2 * math.pi * cx[:, None] * omega)[None, :, :], (dv["Hp"], dv["Wp"], hd // 4))
    a = np.concatenate([ay, ax], -1).reshape(dv["Np"], hd // 2)
    return torch.from_numpy(np.cos(a).astype(np.float32)), torch.from_numpy(np.sin(a).astype(np.float32))


def rope(x, cos, sin):
    """§1 `rotate_half` RoPE of x [..., Np, hd] with cos, sin [Np, hd/2]:
    (x1, x2) -> (x1 cos - x2 sin, x2 cos + x1 sin)."""
    h = x.shape[-1] // 2
    x1, x2 = x[..., :h], x[..., h:]
    return torch.cat([x1 * cos - x2 * sin, x2 * cos + x1 * sin], -1)


def vit_tokens(images, W, cfg):
    """§1 token sequence per camera: [CLS, registers, patches] (DINOv3) or [CLS, patches] plus
    the learned table (learned_pos). Returns [n, prefix + Np, d]."""
    P, n = "img_backbone.", images.shape[0]
    x = F.conv2d(images, W[P + "patch_embed.proj.weight"], W[P + "patch_embed.proj.bias"], stride=16)
    x = x.flatten(2).transpose(1, 2)  # [n, Np, d], patch t = py * Wp + px
    prefix = [W[P + "cls_token"].expand(n, -1, -1)]
    if cfg["vit_kind"] == "dinov3" and cfg["vit_registers"] > 0:
        prefix.append(W[P + "register_tokens"].expand(n, -1, -1))
    x = torch.cat(prefix + [x], 1)
    if cfg["vit_kind"] == "learned_pos":
        x = x + W[P + "pos_embed"]
    return x


def vit_block(x, b, W, cfg, rope_cs, n_prefix):
    """§1 one pre-norm block; b is the block's name prefix. DINOv3: q and v have biases, k has
    none (the middle third of qkv.bias is not read), RoPE on the patch tokens' q and k, and
    LayerScale on both residual branches. rope_cs is None for the learned-position encoder."""
    n, T, d = x.shape
    heads, eps = cfg["vit_heads"], cfg["vit_ln_eps"]
    hd = d // heads
    h = F.layer_norm(x, (d,), W[b + "norm1.weight"], W[b + "norm1.bias"], eps)
    w3, b3 = W[b + "attn.qkv.weight"].split(d), W[b + "attn.qkv.bias"].split(d)
    if rope_cs is None:
        q, k, v = (F.linear(h, w, bias) for w, bias in zip(w3, b3))
    else:
        q, k, v = F.linear(h, w3[0], b3[0]), F.linear(h, w3[1]), F.linear(h, w3[2], b3[2])
    q, k, v = (t.reshape(n, T, heads, hd).transpose(1, 2) for t in (q, k, v))     # [n, heads, T, hd]
    if rope_cs is not None:
        q = torch.cat([q[:, :, :n_prefix], rope(q[:, :, n_prefix:], *rope_cs)], 2)
        k = torch.cat([k[:, :, :n_prefix], rope(k[:, :, n_prefix:], *rope_cs)], 2)
    a = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(hd), dim=-1)             # [n, heads, T, T]
    o = F.linear((a @ v).transpose(1, 2).reshape(n, T, d), W[b + "attn.proj.weight"], W[b + "attn.proj.bias"])
    x = x + (W[b + "ls1.gamma"] * o if rope_cs is not None else o)
    h = F.layer_norm(x, (d,), W[b + "norm2.weight"], W[b + "norm2.bias"], eps)
    h = F.gelu(F.linear(h, W[b + "mlp.fc1.weight"], W[b + "mlp.fc1.bias"]))        # exact erf GELU
    h = F.linear(h, W[b + "mlp.fc2.weight"], W[b + "mlp.fc2.bias"])
    return x + (W[b + "ls2.gamma"] * h if rope_cs is not None else h)


def vit(images, W, cfg):
    """§1. images [n_cams, 3, H, W] -> three taps [n_cams, Hp, Wp, d]: the final LayerNorm of the
    patch tokens after blocks vit_out_idx[0..2]."""
    P, dv, d = "img_backbone.", derived(cfg), cfg["vit_dim"]
    x = vit_tokens(images, W, cfg)
    n_prefix = x.shape[1] - dv["Np"]
    rope_cs = rope_tables(cfg) if cfg["vit_kind"] == "dinov3" else None
    taps = {}
    for i in range(cfg["vit_depth"]):
        x = vit_block(x, f"{P}blocks.{i}.", W, cfg, rope_cs, n_prefix)
        if i in cfg["vit_out_idx"]:
            t = F.layer_norm(x[:, n_prefix:], (d,), W[P + "norm.weight"], W[P + "norm.bias"], cfg["vit_ln_eps"])
            taps[i] = t.reshape(x.shape[0], dv["Hp"], dv["Wp"], d)
    return [taps[i] for i in cfg["vit_out_idx"]]  # vit_out_idx order (not block order) decides k


def fpn(feats, W):
    """§2. three [n, Hp, Wp, d] maps -> four channels-first [n, C, H_l, W_l] levels."""
    f = [t.permute(0, 3, 1, 2) for t in feats]  # channels-first for conv2d
    hp, wp = f[1].shape[-2:]
    c = [up_nearest(f[0], 2 * hp, 2 * wp), f[1], F.max_pool2d(f[2], 2, 2)]
    lat = [F.conv2d(c[l], W[f"img_neck.lateral_convs.{l}.conv.weight"],
                    W[f"img_neck.lateral_convs.{l}.conv.bias"]) for l in range(3)]
    p2 = lat[2]
    p1 = lat[1] + up_nearest(p2, *lat[1].shape[-2:])
    p0 = lat[0] + up_nearest(p1, *lat[0].shape[-2:])
    outs = [F.conv2d(pl, W[f"img_neck.fpn_convs.{l}.conv.weight"], W[f"img_neck.fpn_convs.{l}.conv.bias"],
                     padding=1) for l, pl in enumerate((p0, p1, p2))]
    outs.append(F.conv2d(outs[2], W["img_neck.fpn_convs.3.conv.weight"],
                         W["img_neck.fpn_convs.3.conv.bias"], stride=2, padding=1))
    return outs


def _safe_loc(loc):
    """Clamp sampling locations to [-1, 2]. Exactly equivalent: any location <= -1 or >= 2 puts
    both bilinear corners outside the level (pixel <= -W-0.5 or >= 2W-0.5), so the sample is 0
    either way; it keeps grid_sample's (grid+1)*W arithmetic finite for the huge reference
    points of anchors behind the camera (§3 clamps depth to 1e-5)."""
    return loc.clamp(-1.0, 2.0)


def encoder_layer(i, query, pos, values, geom, cfg, W, msda):
    """§4 layer i. query, pos [N, C]; values: per camera [K, C] FPN rows + camera/level embeds
    (this layer's value_proj is applied here). Returns (after norms.0, norms.1, norms.2)."""
    C, bh, bw = cfg["c_bev"], cfg["bev_h"], cfg["bev_w"]
    N = bh * bw
    a0, a1 = f"encoder.layers.{i}.attentions.0.", f"encoder.layers.{i}.attentions.1."
    da = a1 + "deformable_attention."
    nrm = f"encoder.layers.{i}.norms."
    ffn = f"encoder.layers.{i}.ffns.0.layers."

    # 1. Deformable self-attention: one level, the BEV itself.
    sh, sp = cfg["sa_heads"], cfg["sa_points"]
    q = query + pos
    off = F.linear(q, W[a0 + "sampling_offsets.weight"], W[a0 + "sampling_offsets.bias"]).view(N, sh, 1, sp, 2)
    aw = torch.softmax(F.linear(q, W[a0 + "attention_weights.weight"], W[a0 + "attention_weights.bias"])
                       .view(N, sh, sp), -1).view(N, sh, 1, sp)
    val = F.linear(query, W[a0 + "value_proj.weight"], W[a0 + "value_proj.bias"]).view(1, N, sh, C // sh)
    hh, ww = torch.meshgrid(torch.arange(bh, dtype=torch.float32), torch.arange(bw, dtype=torch.float32),
                            indexing="ij")
    ref = torch.stack([(ww.reshape(-1) + 0.5) / bw, (hh.reshape(-1) + 0.5) / bh], -1)  # [N, 2] (x, y)
    loc = ref.view(N, 1, 1, 1, 2) + off / torch.tensor([bw, bh], dtype=torch.float32)
    shapes = torch.tensor([[bh, bw]], dtype=torch.int64)
    sa = msda(val, shapes, _safe_loc(loc)[None], aw[None])[0]
    query = query + F.linear(sa, W[a0 + "output_proj.weight"], W[a0 + "output_proj.bias"])
    query = F.layer_norm(query, (C,), W[nrm + "0.weight"], W[nrm + "0.bias"], LN_EPS)
    out_sa = query

    # 2. Spatial cross-attention into every camera that sees the cell.
    ch, cl, cp, Z = cfg["ca_heads"], cfg["ca_levels"], cfg["ca_points"], cfg["z_anchors"]
    q = query + pos
    off = F.linear(q, W[da + "sampling_offsets.weight"], W[da + "sampling_offsets.bias"]).view(N, ch, cl, cp, 2)
    aw = torch.softmax(F.linear(q, W[da + "attention_weights.weight"], W[da + "attention_weights.bias"])
                       .view(N, ch, cl * cp), -1).view(N, ch, cl, cp)
    lvl_shapes = torch.tensor(derived(cfg)["levels"], dtype=torch.int64)             # [L, 2] (H, W)
    normaliser = lvl_shapes.flip(-1).to(torch.float32)                                # [L, 2] (W, H)
    ref_cam = torch.from_numpy(geom["ref_cam"])                                       # [n_cams, N, Z, 2]
    anchor = torch.arange(cp) % Z                                                     # point p -> z = p mod Z
    slots = torch.zeros(N, C)
    for c in range(cfg["n_cams"]):
        idx = torch.from_numpy(np.nonzero(geom["visible_any"][c])[0])  # only cells camera c sees
        if idx.numel() == 0:
            continue
        V = F.linear(values[c], W[da + "value_proj.weight"], W[da + "value_proj.bias"]).view(1, -1, ch, C // ch)
        r = ref_cam[c, idx][:, anchor]                                                # [n, P, 2]
        loc = r.view(-1, 1, 1, cp, 2) + off[idx] / normaliser.view(1, 1, cl, 1, 2)    # [n, heads, L, P, 2]
        slots.index_add_(0, idx, msda(V, lvl_shapes, _safe_loc(loc)[None], aw[idx][None])[0])
    count = torch.from_numpy(geom["count"]).clamp(min=1).to(torch.float32)
    slots = slots / count[:, None]
    query = query + F.linear(slots, W[a1 + "output_proj.weight"], W[a1 + "output_proj.bias"])
    query = F.layer_norm(query, (C,), W[nrm + "1.weight"], W[nrm + "1.bias"], LN_EPS)
    out_ca = query

    # 3. FFN (ReLU), residual, LN.
    h = F.relu(F.linear(query, W[ffn + "0.0.weight"], W[ffn + "0.0.bias"]))
    query = query + F.linear(h, W[ffn + "1.weight"], W[ffn + "1.bias"])
    query = F.layer_norm(query, (C,), W[nrm + "2.weight"], W[nrm + "2.bias"], LN_EPS)
    return out_sa, out_ca, query


def forward(weights, cfg, geom, images, msda=multi_scale_deformable_attn_pytorch):
    """Run the tokenizer. weights: {name: float32 tensor}; images: float32 [n_cams, 3, img_h, img_w].
    Returns {stage name: float32 tensor} with the names and channels-last layouts of model.md's
    "Stage outputs" table. `msda` can be swapped (the self-test runs the naive one)."""
    W = weights
    C, bh, bw = cfg["c_bev"], cfg["bev_h"], cfg["bev_w"]
    out = {}
    with torch.no_grad():
        feats = vit(images, W, cfg)
        for k, f in enumerate(feats):
            out[f"image_features.{k}"] = f
        levels = fpn(feats, W)
        for l, o in enumerate(levels):
            out[f"fpn.{l}"] = o.permute(0, 2, 3, 1)

        # Values of the cross-attention: per camera, levels flattened row-major and concatenated,
        # plus cams_embeds[c] + level_embeds[l] (§4, step 2); value_proj is applied in the layer.
        cams, lvl = W["transformer.cams_embeds"], W["transformer.level_embeds"]
        values = [torch.cat([out[f"fpn.{l}"][c].reshape(-1, C) + (cams[c] + lvl[l])
                             for l in range(len(levels))], 0) for c in range(cfg["n_cams"])]

        pos = F.linear(torch.from_numpy(bev_pos_features(cfg)), W["bev_pos_proj.weight"], W["bev_pos_proj.bias"])
        query = W["bev_embedding.weight"]
        for i in range(cfg["enc_layers"]):
            sa, ca, query = encoder_layer(i, query, pos, values, geom, cfg, W, msda)
            out[f"bev.layer{i}.sa"] = sa.view(bh, bw, C)
            out[f"bev.layer{i}.ca"] = ca.view(bh, bw, C)
            out[f"bev.layer{i}"] = query.view(bh, bw, C)

        bev = query.view(bh, bw, C).permute(2, 0, 1)[None]  # [1, C, bev_h, bev_w]
        p = cfg["tok_patch"]
        tok = F.conv2d(bev, W["patchify.proj.weight"], W["patchify.proj.bias"], stride=p)
        out["scene_tokens"] = tok[0].permute(1, 2, 0)       # [32, 32, c_tok]
    return {k: v.contiguous() for k, v in out.items()}
