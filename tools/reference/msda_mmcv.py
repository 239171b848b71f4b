"""Multi-scale deformable attention, as mmcv defines it (docs/model.md §4).

`multi_scale_deformable_attn_pytorch` reproduces mmcv.ops.multi_scale_deform_attn's pure-PyTorch
version operation for operation (same signature, layouts and grid_sample call):
    value               [bs, num_keys, num_heads, head_dim]   levels concatenated, each row-major (y, x)
    value_spatial_shapes [L, 2] int64 (H_l, W_l)
    sampling_locations  [bs, nq, num_heads, L, P, 2]          (x, y) normalised to [0, 1]
    attention_weights   [bs, nq, num_heads, L, P]
    -> out              [bs, nq, num_heads * head_dim]         channel = head * head_dim + d

`msda_naive` and `msda_loops` are independent implementations (explicit bilinear corner weights,
zero padding, float64) used only by the self-test to validate the grid_sample version.
"""
import torch
import torch.nn.functional as F


def _shapes_list(value_spatial_shapes):
    return [(int(h), int(w)) for h, w in torch.as_tensor(value_spatial_shapes).tolist()]


def multi_scale_deformable_attn_pytorch(value, value_spatial_shapes, sampling_locations,
                                        attention_weights):
    bs, _, num_heads, embed_dims = value.shape
    _, num_queries, num_heads, num_levels, num_points, _ = sampling_locations.shape
    shapes = _shapes_list(value_spatial_shapes)
    value_list = value.split([h * w for h, w in shapes], dim=1)
    # grid_sample's normalised coordinates: -1 and +1 are the outer pixel edges
    # (align_corners=False), so pixel = loc * size - 0.5.
    sampling_grids = 2 * sampling_locations - 1
    sampling_value_list = []
    for level, (h, w) in enumerate(shapes):
        # [bs, h*w, heads, hd] -> [bs*heads, hd, h, w]
        value_l = value_list[level].flatten(2).transpose(1, 2).reshape(bs * num_heads, embed_dims, h, w)
        # [bs, nq, heads, P, 2] -> [bs*heads, nq, P, 2]
        grid_l = sampling_grids[:, :, :, level].transpose(1, 2).flatten(0, 1)
        # -> [bs*heads, hd, nq, P]
        sampling_value_list.append(F.grid_sample(value_l, grid_l, mode="bilinear",
                                                 padding_mode="zeros", align_corners=False))
    # [bs, nq, heads, L, P] -> [bs*heads, 1, nq, L*P]
    attention_weights = attention_weights.transpose(1, 2).reshape(
        bs * num_heads, 1, num_queries, num_levels * num_points)
    output = (torch.stack(sampling_value_list, dim=-2).flatten(-2) * attention_weights).sum(-1).view(
        bs, num_heads * embed_dims, num_queries)
    return output.transpose(1, 2).contiguous()


def msda_naive(value, value_spatial_shapes, sampling_locations, attention_weights):
    """Vectorised gather with explicit bilinear corners, zero padding, float64 arithmetic.

    Same contract as multi_scale_deformable_attn_pytorch; returns the input's dtype.
    """
    bs, _, heads, hd = value.shape
    _, nq, _, n_levels, n_points, _ = sampling_locations.shape
    v64 = value.double()
    loc = sampling_locations.double()
    aw = attention_weights.double()
    out = torch.zeros(bs, nq, heads, hd, dtype=torch.float64)
    b_idx = torch.arange(bs).view(bs, 1, 1, 1)
    h_idx = torch.arange(heads).view(1, 1, heads, 1)
    start = 0
    for level, (H, W) in enumerate(_shapes_list(value_spatial_shapes)):
        px = loc[:, :, :, level, :, 0] * W - 0.5  # [bs, nq, heads, P], pixel units
        py = loc[:, :, :, level, :, 1] * H - 0.5
        x0, y0 = torch.floor(px), torch.floor(py)
        fx, fy = px - x0, py - y0
        for dy, dx, wgt in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)),
                            (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
            cx, cy = x0 + dx, y0 + dy
            inside = (cx >= 0) & (cx < W) & (cy >= 0) & (cy < H)  # zero padding outside
            key = start + (cy.clamp(0, H - 1) * W + cx.clamp(0, W - 1)).long()
            sample = v64[b_idx, key, h_idx]  # [bs, nq, heads, P, hd]
            w = torch.where(inside, wgt * aw[:, :, :, level], torch.zeros((), dtype=torch.float64))
            out += (w.unsqueeze(-1) * torch.where(inside.unsqueeze(-1), sample,
                                                  torch.zeros((), dtype=torch.float64))).sum(3)
        start += H * W
    return out.reshape(bs, nq, heads * hd).to(value.dtype)


def msda_loops(value, value_spatial_shapes, sampling_locations, attention_weights):
    """Scalar python loops straight from the formula in docs/model.md §4 (tiny inputs only)."""
    bs, _, heads, hd = value.shape
    _, nq, _, n_levels, n_points, _ = sampling_locations.shape
    v, loc, aw = value.tolist(), sampling_locations.tolist(), attention_weights.tolist()
    shapes = _shapes_list(value_spatial_shapes)
    starts = [sum(h * w for h, w in shapes[:l]) for l in range(len(shapes))]
    out = [[[0.0] * (heads * hd) for _ in range(nq)] for _ in range(bs)]
    for b in range(bs):
        for q in range(nq):
            for h in range(heads):
                for l, (H, W) in enumerate(shapes):
                    for p in range(n_points):
                        x, y = loc[b][q][h][l][p]
                        px, py = x * W - 0.5, y * H - 0.5
                        x0, y0 = int(px // 1), int(py // 1)
                        for yy in (y0, y0 + 1):
                            for xx in (x0, x0 + 1):
                                if not (0 <= xx < W and 0 <= yy < H):
                                    continue
                                wgt = (1 - abs(px - xx)) * (1 - abs(py - yy)) * aw[b][q][h][l][p]
                                row = v[b][starts[l] + yy * W + xx][h]
                                for j in range(hd):
                                    out[b][q][h * hd + j] += wgt * row[j]
    return torch.tensor(out, dtype=value.dtype)
