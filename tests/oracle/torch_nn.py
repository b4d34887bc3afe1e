"""torch_nn.py DUMP — recomputes nn_dump.c's linear layer and LSTM step with PyTorch (float64,
the same weights) and compares outputs and gradients; exit 1 on a mismatch, 0 when all agree."""
import sys

import torch

B, C, OC, I, H = 2, 6, 3, 5, 4
d = {}
with open(sys.argv[1]) as f:
    for line in f:
        name, n, *vals = line.split()
        assert len(vals) == int(n), name
        d[name] = torch.tensor([float(v) for v in vals], dtype=torch.float64)

def t(name, *shape, grad=False):
    return d[name].reshape(*shape).clone().requires_grad_(grad)

fails = 0
def cmp(what, ours, theirs, tol=2e-5):
    global fails
    err = (ours.reshape(-1) - theirs.detach().reshape(-1)).abs().max().item()
    ok = err <= tol * max(1.0, theirs.detach().abs().max().item())
    print(("ok  " if ok else "FAIL"), f"{what}: max |cncnet - torch| = {err:.3g}")
    fails += not ok

lin = torch.nn.Linear(C, OC).double()
with torch.no_grad():
    lin.weight.copy_(t("lin_w", OC, C)); lin.bias.copy_(t("lin_b", OC))
inp = t("lin_inp", B, C, grad=True)
out = lin(inp)
(out * t("lin_r", B, OC)).sum().backward()
cmp("linear out", d["lin_out"], out)
cmp("linear dinp", d["lin_dinp"], inp.grad)
cmp("linear dw", d["lin_dw"], lin.weight.grad)
cmp("linear db", d["lin_db"], lin.bias.grad)

cell = torch.nn.LSTMCell(I, H).double()  # gate order i, f, g, o, as nn.LSTM
with torch.no_grad():
    cell.weight_ih.copy_(t("wih", 4 * H, I)); cell.weight_hh.copy_(t("whh", 4 * H, H))
    cell.bias_ih.copy_(t("bih", 4 * H)); cell.bias_hh.copy_(t("bhh", 4 * H))
x, hp, cp = t("x", B, I, grad=True), t("hp", B, H, grad=True), t("cp", B, H, grad=True)
h, c = cell(x, (hp, cp))
((h * t("rh", B, H)).sum() + (c * t("rc", B, H)).sum()).backward()
cmp("lstm h", d["h"], h); cmp("lstm c", d["c"], c)
cmp("lstm dx", d["dx"], x.grad); cmp("lstm dh_prev", d["dhp"], hp.grad)
cmp("lstm dc_prev", d["dcp"], cp.grad)
cmp("lstm dw_ih", d["dwih"], cell.weight_ih.grad); cmp("lstm dw_hh", d["dwhh"], cell.weight_hh.grad)
cmp("lstm db_ih", d["dbih"], cell.bias_ih.grad); cmp("lstm db_hh", d["dbhh"], cell.bias_hh.grad)
sys.exit(1 if fails else 0)
