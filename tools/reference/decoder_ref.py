"""PyTorch reference of the DriveTok decoder and task heads ("full" mode), written from
docs/model.md §6 and §7 (cited as §n), independently of the C++ runtime: the sequence is kept
in its natural order [CLS | scene tokens row-major | view tokens camera by camera] and the
attention mask is applied densely (the runtime reorders tokens and tiles the mask; the
results must agree).

Entry points:
    has_decoder(cfg)                           True when the config has decoder blocks
    validate_decoder_config(cfg)               raises ValueError on an unusable decoder config
    decoder_weight_shapes(cfg)                 {name: shape} of every §6 / §7 weight, table order
    check_decoder_weights(weights, cfg)        raises ValueError naming missing / misshaped tensors
    compute_view_geometry(cfg, cams)           rays [n_cams, Np, 6] f32, token_vis [n_cams, 1024] bool
    attention_mask(cfg, token_vis)             bool [T, T], True = may attend (§6)
    decoder_forward(W, cfg, vgeom, scene)      {stage name: tensor} of docs/model.md "Stage outputs"
"""
import math

import numpy as np
import torch
import torch.nn.functional as F

import drivetok_ref as enc

LN_EPS = 1e-5
R_RAY = 64          # §6 ray MLP width
SLICES = 8          # §6 visibility slices, §7 FiLM slices
CO = 64             # §7 occupancy plane channels
OCC_CLASSES = 18
SEM_CLASSES = 17
OCC_OUT = (200, 200, 16)   # X, Y, Z
VIEW_CH = {"rgb": 3, "depth": 1, "sem": SEM_CLASSES}
DEPTH_EPS = 1e-5


def has_decoder(cfg):
    return int(cfg.get("dec_blocks", 0)) > 0


def validate_decoder_config(cfg):
    for k in ("dec_blocks", "dec_dim", "dec_heads"):
        if k not in cfg or not isinstance(cfg[k], int) or cfg[k] < 0:
            raise ValueError(f"config {k} missing or not a non-negative integer")
    if cfg["dec_blocks"] == 0:
        raise ValueError("config has no decoder (dec_blocks = 0): full mode needs one")
    if cfg["dec_dim"] != cfg["c_tok"]:
        raise ValueError(f"dec_dim {cfg['dec_dim']} must equal c_tok {cfg['c_tok']} (§6)")
    if cfg["dec_heads"] == 0 or cfg["dec_dim"] % cfg["dec_heads"]:
        raise ValueError("dec_dim must be divisible by dec_heads")


def decoder_weight_shapes(cfg):
    """§6 and §7 tables, in order."""
    D, n_cams, p = cfg["dec_dim"], cfg["n_cams"], cfg["tok_patch"]
    np_ = enc.derived(cfg)["Np"]
    s = {"decoder.cls_token": [1, 1, D], "decoder.scene_pos_embed": [1, 1024, D],
         "decoder.mask_token": [1, 1, D], "decoder.view_pos_embed": [1, np_, D],
         "decoder.cams_embeds": [n_cams, D],
         "decoder.ray_mlp.fc1.weight": [R_RAY, 6], "decoder.ray_mlp.fc1.bias": [R_RAY],
         "decoder.ray_mlp.fc2.weight": [R_RAY, R_RAY], "decoder.ray_mlp.fc2.bias": [R_RAY],
         "decoder.ray_proj.weight": [D, R_RAY], "decoder.ray_proj.bias": [D]}
    for i in range(cfg["dec_blocks"]):
        b = f"decoder.blocks.{i}."
        s.update({b + "norm1.weight": [D], b + "norm1.bias": [D],
                  b + "attn.qkv.weight": [3 * D, D], b + "attn.qkv.bias": [3 * D],
                  b + "attn.proj.weight": [D, D], b + "attn.proj.bias": [D],
                  b + "norm2.weight": [D], b + "norm2.bias": [D],
                  b + "mlp.fc1.weight": [4 * D, D], b + "mlp.fc1.bias": [4 * D],
                  b + "mlp.fc2.weight": [D, 4 * D], b + "mlp.fc2.bias": [D]})
    s.update({"decoder.norm.weight": [D], "decoder.norm.bias": [D],
              "heads.occ.norm.weight": [D], "heads.occ.norm.bias": [D],
              "heads.occ.proj.weight": [p * p * CO, D], "heads.occ.proj.bias": [p * p * CO],
              "heads.occ.dw.weight": [CO, 1, 3, 3], "heads.occ.dw.bias": [CO],
              "heads.occ.pw.weight": [CO, CO, 1, 1], "heads.occ.pw.bias": [CO],
              "heads.occ.film.scale": [SLICES, CO], "heads.occ.film.shift": [SLICES, CO],
              "heads.occ.cls.weight": [OCC_CLASSES, CO], "heads.occ.cls.bias": [OCC_CLASSES]})
    for name in ("rgb", "depth", "sem"):
        ch = VIEW_CH[name]
        s[f"heads.{name}.proj.weight"] = [256 * ch, D]
        s[f"heads.{name}.proj.bias"] = [256 * ch]
        s[f"heads.{name}.refine.weight"] = [ch, ch, 3, 3]
        s[f"heads.{name}.refine.bias"] = [ch]
        if name == "depth":
            s["heads.depth.affine.weight"] = [2, D]
            s["heads.depth.affine.bias"] = [2]
    return s


def check_decoder_weights(weights, cfg):
    enc.check_shapes(weights, decoder_weight_shapes(cfg), "decoder weights")


# ---------------------------------------------------------------------------------------------
# §6 geometry, float64, stored as float32 / bool


def compute_view_geometry(cfg, cams):
    """Plücker rays of every patch centre and the token visibility mask M."""
    hp, wp = cfg["img_h"] // 16, cfg["img_w"] // 16
    py, px = np.meshgrid(np.arange(hp, dtype=np.float64), np.arange(wp, dtype=np.float64), indexing="ij")
    pix = np.stack([16 * px + 8, 16 * py + 8, np.ones_like(px)], -1).reshape(-1, 3)   # [Np, 3]
    rays = []
    for cam in cams:
        W_r, H_r = cam["image_size"]
        K = np.diag([cfg["img_w"] / W_r, cfg["img_h"] / H_r, 1.0]) @ cam["K"]
        R = enc.quat_to_R(cam["q"])
        d = pix @ np.linalg.inv(K).T @ R.T                                           # [Np, 3] ego frame
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        m = np.cross(np.broadcast_to(cam["t"], d.shape), d)
        rays.append(np.concatenate([d, m], 1))
    rays = np.stack(rays).astype(np.float32)                                         # [n_cams, Np, 6]

    # Token visibility: every cell centre of the token at 8 height slices.
    pc, p = cfg["pc_range"], cfg["tok_patch"]
    x, y = enc.bev_cell_centres(cfg)                                                  # [N], n = h*bev_w + w
    z = pc[2] + (np.arange(SLICES, dtype=np.float64) + 0.5) / SLICES * (pc[5] - pc[2])
    n = x.shape[0]
    pts = np.stack([np.repeat(x[:, None], SLICES, 1), np.repeat(y[:, None], SLICES, 1),
                    np.repeat(z[None, :], n, 0), np.ones((n, SLICES))], -1)          # [N, S, 4]
    l2i = np.stack([enc.lidar2img(c, cfg) for c in cams])
    q = np.einsum("cij,nsj->cnsi", l2i, pts)
    depth = q[..., 2]
    u = q[..., 0] / np.maximum(depth, DEPTH_EPS) / cfg["img_w"]
    v = q[..., 1] / np.maximum(depth, DEPTH_EPS) / cfg["img_h"]
    cell_vis = ((depth > DEPTH_EPS) & (u > 0) & (u < 1) & (v > 0) & (v < 1)).any(-1)  # [n_cams, N]
    bh, bw = cfg["bev_h"], cfg["bev_w"]
    tok = cell_vis.reshape(-1, 32, p, 32, p).any(axis=(2, 4))                           # [n_cams, 32, 32]
    return {"rays": rays, "token_vis": tok.reshape(-1, 1024), "bev": (bh, bw)}


def attention_mask(cfg, token_vis):
    """§6: True where query a may attend to key b, sequence [CLS | 1024 scene | views]."""
    n_cams, np_ = cfg["n_cams"], enc.derived(cfg)["Np"]
    T = 1 + 1024 + n_cams * np_
    m = torch.ones(T, T, dtype=torch.bool)
    sv = torch.from_numpy(np.repeat(token_vis.T, np_, axis=1))                       # [1024, n_cams*Np]
    m[1:1025, 1025:] = sv
    m[1025:, 1:1025] = sv.T
    return m


# ---------------------------------------------------------------------------------------------
# §6 decoder and §7 heads, float32


def _ln(x, W, prefix):
    return F.layer_norm(x, (x.shape[-1],), W[prefix + ".weight"], W[prefix + ".bias"], LN_EPS)


def _masked_attention(q, k, v, mask):
    """q, k, v [heads, T, hd]; masked weights exactly 0; rows allowing nothing give 0."""
    s = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
    s = s.masked_fill(~mask, float("-inf"))
    a = torch.softmax(s, -1)
    a = torch.where(mask.any(-1, keepdim=True), a, torch.zeros_like(a))
    return a @ v


def _view_head(W, name, vtok, cfg):
    """§7 view head on V' [n_cams, Np, D] -> r [n_cams, H, W, Ch]."""
    ch, H, Wd = VIEW_CH[name], cfg["img_h"], cfg["img_w"]
    hp, wp = H // 16, Wd // 16
    U = F.linear(vtok, W[f"heads.{name}.proj.weight"], W[f"heads.{name}.proj.bias"])   # [n, Np, 256*Ch]
    u = U.reshape(-1, hp, wp, 16, 16, ch).permute(0, 1, 3, 2, 4, 5).reshape(-1, H, Wd, ch)
    g = F.gelu(u).permute(0, 3, 1, 2)                                                    # [n, Ch, H, W]
    c = F.conv2d(g, W[f"heads.{name}.refine.weight"], W[f"heads.{name}.refine.bias"], padding=1)
    return u + c.permute(0, 2, 3, 1)


def decoder_forward(W, cfg, vgeom, scene_tokens):
    """scene_tokens [32, 32, c_tok] (§5) -> {stage name: tensor} (docs/model.md, full mode)."""
    D, heads, n_cams = cfg["dec_dim"], cfg["dec_heads"], cfg["n_cams"]
    hp, wp = cfg["img_h"] // 16, cfg["img_w"] // 16
    np_ = hp * wp
    out = {}
    with torch.no_grad():
        rays = torch.from_numpy(vgeom["rays"]).reshape(-1, 6)                           # [Nv, 6]
        h = F.gelu(F.linear(rays, W["decoder.ray_mlp.fc1.weight"], W["decoder.ray_mlp.fc1.bias"]))
        h = F.linear(h, W["decoder.ray_mlp.fc2.weight"], W["decoder.ray_mlp.fc2.bias"])
        ray_emb = F.linear(h, W["decoder.ray_proj.weight"], W["decoder.ray_proj.bias"]).reshape(n_cams, np_, D)
        view = (W["decoder.mask_token"][0] + W["decoder.view_pos_embed"][0][None]
                + W["decoder.cams_embeds"][:, None] + ray_emb)                           # [n_cams, Np, D]
        out["decoder.view_init"] = view.reshape(n_cams, hp, wp, D)
        out["decoder.rays"] = torch.from_numpy(vgeom["rays"]).reshape(n_cams, hp, wp, 6)

        scene = scene_tokens.reshape(1024, D) + W["decoder.scene_pos_embed"][0]
        x = torch.cat([W["decoder.cls_token"][0], scene, view.reshape(-1, D)], 0)      # [T, D]
        mask = attention_mask(cfg, vgeom["token_vis"])
        hd = D // heads
        for i in range(cfg["dec_blocks"]):
            b = f"decoder.blocks.{i}."
            y = _ln(x, W, b + "norm1")
            qkv = F.linear(y, W[b + "attn.qkv.weight"], W[b + "attn.qkv.bias"])
            q, k, v = (t.reshape(-1, heads, hd).transpose(0, 1) for t in qkv.split(D, -1))
            o = _masked_attention(q, k, v, mask).transpose(0, 1).reshape(-1, D)
            x = x + F.linear(o, W[b + "attn.proj.weight"], W[b + "attn.proj.bias"])
            y = F.gelu(F.linear(_ln(x, W, b + "norm2"), W[b + "mlp.fc1.weight"], W[b + "mlp.fc1.bias"]))
            x = x + F.linear(y, W[b + "mlp.fc2.weight"], W[b + "mlp.fc2.bias"])
        Y = _ln(x, W, "decoder.norm")
        out["decoder.cls"] = Y[:1]
        Bp = Y[1:1025].reshape(32, 32, D)
        Vp = Y[1025:].reshape(n_cams, np_, D)
        out["decoder.scene_tokens"] = Bp
        out["decoder.view_tokens"] = Vp.reshape(n_cams, hp, wp, D)

        # §7 occupancy.
        p, bh, bw = cfg["tok_patch"], cfg["bev_h"], cfg["bev_w"]
        E = F.linear(_ln(Bp.reshape(1024, D), W, "heads.occ.norm"), W["heads.occ.proj.weight"],
                     W["heads.occ.proj.bias"])
        P0 = E.reshape(32, 32, p, p, CO).permute(0, 2, 1, 3, 4).reshape(bh, bw, CO)
        c = P0.permute(2, 0, 1)[None]
        c = F.conv2d(c, W["heads.occ.dw.weight"], W["heads.occ.dw.bias"], padding=1, groups=CO)
        c = F.gelu(F.conv2d(c, W["heads.occ.pw.weight"], W["heads.occ.pw.bias"]))
        P1 = c[0].permute(1, 2, 0)                                                         # [bh, bw, Co]
        g = F.gelu(P1[:, :, None, :] * (1 + W["heads.occ.film.scale"]) + W["heads.occ.film.shift"])
        L = F.linear(g, W["heads.occ.cls.weight"], W["heads.occ.cls.bias"])               # [bh, bw, S, 18]
        X, Yo, Z = OCC_OUT
        interp = F.interpolate(L.permute(3, 2, 0, 1)[None], size=(Z, Yo, X), mode="trilinear",
                               align_corners=False)[0]                                     # [18, Z, Y, X]
        out["heads.occupancy"] = interp.permute(3, 2, 1, 0)                               # [X, Y, Z, 18]

        # §7 view heads.
        out["heads.rgb"] = _view_head(W, "rgb", Vp, cfg)
        out["heads.semantics"] = _view_head(W, "sem", Vp, cfg)
        r = _view_head(W, "depth", Vp, cfg)[..., 0]                                       # [n, H, W]
        ab = F.linear(Vp.mean(1), W["heads.depth.affine.weight"], W["heads.depth.affine.bias"])  # [n, 2]
        a, bb = F.softplus(ab[:, 0]), ab[:, 1]
        out["heads.depth"] = a[:, None, None] * F.softplus(r) + bb[:, None, None]
        out["heads.depth_affine"] = torch.stack([a, bb], 1)
    return {k: v.contiguous() for k, v in out.items()}
