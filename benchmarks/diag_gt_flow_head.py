"""Diagnostic: how well does the paper's pose head recover the pose from *ground-truth* flow?

Builds the rigid flow map (``vs_lightning.models.losses.rigid_flow``, the same target as the
flow loss) of rendered training and validation pairs at the network's 1/4 resolution and
trains only a :class:`~vs_lightning.models.head.PoseHead` on it (Adam 1e-3, cosine, PoseNet
loss in metres). If the head gets translation from perfect flow but the full network does not,
the learned flow is what limits translation.

    python benchmarks/diag_gt_flow_head.py --root data/synthetic --train-pairs 12000 --steps 800

Prints median translation / rotation errors on the validation pairs for the head on ground-truth
flow, on flow + inverse depth, on flow + Gaussian noise, and the "no motion" baseline.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))


def collect(loader, flow_hw):
    import torch

    from vs_lightning.models.losses import rigid_flow

    flows, inv_depths, poses = [], [], []
    for b in loader:
        f, valid = rigid_flow(b["current_depth"].float(), b["K"].float(), b["T_c_cs"].float(), flow_hw)
        flows.append(torch.where(valid[:, None], f, torch.zeros_like(f)))
        H, W = b["current_depth"].shape[-2:]
        z = b["current_depth"].float()[:, H // (2 * flow_hw[0])::H // flow_hw[0], W // (2 * flow_hw[1])::W // flow_hw[1]]
        inv_depths.append(torch.where(z > 0, 1.0 / z.clamp_min(1e-3), torch.zeros_like(z))[:, None])
        poses.append(b["pose"].float())
    return torch.cat(flows), torch.cat(inv_depths), torch.cat(poses)


def errors(pred, target):
    """Median translation (cm) and rotation (deg) errors of raw predictions."""
    from vs_lightning.models.module import pose_errors

    t_err, r_err = pose_errors(pred, target)
    return 100.0 * float(t_err.median()), float(r_err.median())


def fit_head(x_train, y_train, x_val, y_val, steps: int, batch: int, beta: float, seed: int):
    import torch

    from vs_lightning.models.head import PoseHead
    from vs_lightning.models.losses import PoseNetLoss

    torch.manual_seed(seed)
    head = PoseHead(x_train[0].numel(), fc_dim=512, dropout=0.0)
    opt = torch.optim.Adam(head.parameters(), 1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    loss = PoseNetLoss(beta=beta)
    for _ in range(steps):
        i = torch.randint(0, len(x_train), (batch,))
        value = loss(head(x_train[i]), y_train[i])["loss"]
        opt.zero_grad()
        value.backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        return errors(head(x_val), y_val)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(REPO / "data" / "synthetic"))
    ap.add_argument("--image-size", type=int, nargs=2, default=[96, 128], metavar=("H", "W"))
    ap.add_argument("--train-pairs", type=int, default=12000)
    ap.add_argument("--val-pairs", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=800)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--beta", type=float, default=10.0)
    ap.add_argument("--noise-px", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    import torch

    from vs_lightning.data.datamodule import PairDataModule
    from vs_lightning.errors import VSLightningError
    from vs_lightning.models.flownet import flow_map_size

    torch.set_num_threads(1)
    try:
        dm = PairDataModule(args.root, image_size=args.image_size, batch_size=64, num_workers=2,
                            val_pairs=args.val_pairs, return_depth=True, pairs_per_epoch=args.train_pairs,
                            seed=args.seed)
        dm.setup("fit")
    except VSLightningError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    hw = flow_map_size(args.image_size)
    t0 = time.time()
    f_tr, z_tr, y_tr = collect(dm.train_dataloader(), hw)
    f_va, z_va, y_va = collect(dm.val_dataloader(), hw)
    print(f"{len(f_tr)} train / {len(f_va)} val pairs in {time.time() - t0:.0f} s; mean |flow| "
          f"{float(f_va.norm(dim=1).mean()):.2f} px at {hw[0]}x{hw[1]}")
    identity = torch.tensor([[0.0, 0, 0, 1, 0, 0, 0]]).expand(len(y_va), 7)
    rows = [("no motion", errors(identity, y_va))]
    gen = torch.Generator().manual_seed(args.seed)
    noisy_tr = f_tr + args.noise_px * torch.randn(f_tr.shape, generator=gen)
    noisy_va = f_va + args.noise_px * torch.randn(f_va.shape, generator=gen)
    for name, xt, xv in (("ground-truth flow", f_tr, f_va),
                         ("ground-truth flow + inverse depth", torch.cat([f_tr, z_tr], 1), torch.cat([f_va, z_va], 1)),
                         (f"ground-truth flow + {args.noise_px} px noise", noisy_tr, noisy_va)):
        rows.append((name, fit_head(xt, y_tr, xv, y_va, args.steps, args.batch, args.beta, args.seed)))
    print(f"head trained {args.steps} steps x {args.batch} pairs, beta {args.beta:g}; median errors on val:")
    for name, (t, r) in rows:
        print(f"  {name:40s} {t:6.2f} cm  {r:5.2f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
