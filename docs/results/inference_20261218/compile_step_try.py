import time, torch, statistics
import torch.nn.functional as F
torch.set_num_threads(1)
from lerobot_baat.policy import ar_transformer as art
kw = dict(levels=(8,5,5,5), num_slots=16, d_model=128, n_layers=2, n_heads=4, dim_feedforward=512, dropout=0.0, max_prefix_len=8)
torch.manual_seed(0)
m = art.FactorizedARTransformer(**kw).eval()
B, P, S = 1, 3, 3 + 16
H, dh = 4, 32
def step(x, pos, kbuf, vbuf, stacked_w, stacked_b):
    # x (B,1,d); pos: 0-dim long tensor; kbuf/vbuf: per layer (B,H,S,dh)
    valid = (torch.arange(S) <= pos)[None, None, None, :]  # (1,1,1,S)
    for i, blk in enumerate(m.blocks):
        y = blk.ln1(x)
        q, k, v = blk.attn.qkv(y).view(B, 1, 3, H, dh).permute(2, 0, 3, 1, 4)
        kbuf[i].index_copy_(2, pos.view(1), k)
        vbuf[i].index_copy_(2, pos.view(1), v)
        a = F.scaled_dot_product_attention(q, kbuf[i], vbuf[i], attn_mask=valid)
        x = x + blk.attn.proj(a.transpose(1, 2).reshape(B, 1, 128))
        x = x + blk.ff(blk.ln2(x))
    h = m.ln_f(x)[:, -1]
    return F.linear(h, stacked_w, stacked_b).view(B, 4, -1).argmax(-1)
kb = torch.zeros(2, B, H, S, dh); vb = torch.zeros(2, B, H, S, dh)
w, b = m._stacked_heads()
x = torch.randn(B, 1, 128)
with torch.no_grad():
    for name, fn in (("eager", step), ("compiled", torch.compile(step, dynamic=False))):
        t0 = time.perf_counter()
        fn(x, torch.tensor(5), kb, vb, w, b)
        print(name, "first call", time.perf_counter() - t0)
        ts = []
        for i in range(200):
            s = time.perf_counter(); fn(x, torch.tensor(3 + i % 16), kb, vb, w, b); ts.append(time.perf_counter() - s)
        print(name, "per step us", statistics.median(ts) * 1e6)
