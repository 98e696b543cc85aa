#!/usr/bin/env python3
"""Our rasterizer's step next to gsplat's, on the same Gaussians and cameras.

    python3 scripts/gsplat_side_by_side.py GSPLAT_SRC EXPORT_DIR [--iters N] [--warmup N]

GSPLAT_SRC  a gsplat source tree (nerfstudio-project/gsplat, with its glm submodule under
            gsplat/cuda/csrc/third_party/glm); it is JIT-built here with only the 3DGS kernels
            (BUILD_3DGS=1, NUM_CHANNELS=3, sm_90 unless TORCH_CUDA_ARCH_LIST says otherwise).
EXPORT_DIR  written by `bench_rasterizer --export DIR`: room_<N>.ply (standard 3DGS PLY) and rows.json
            (every bench row's camera, K and T_cam_world, with our forward / backward / step medians).

For every row, gsplat's `rasterization()` (pinhole, SH degree 3, packed=False as its trainer defaults,
tile 16) on the PLY's Gaussians with gsplat's own activations (exp scales, sigmoid opacities):
  forward   rasterization() with autograd recording (it keeps what backward needs, as ours does),
  backward  the image's backward pass from a fixed dL/dimage (through the rasterizer and activations),
  step      forward + L1 loss + backward + torch.optim.Adam(fused=True) over the five parameter groups
            with the learning rates of our bench. Our step also has the 0.2 D-SSIM term of the
            mapping loss (gsplat's trainer takes SSIM from another package): it favours gsplat.
CUDA events, median over --iters after --warmup. Prints a table and one JSON line. The visible counts
(radii > 0) of both are printed side by side: the same scene and camera must give nearly the same.
"""
import argparse
import json
import os
import sys
import time
import types


def stub_missing_console():
    # gsplat prints its build messages through `rich`; where that is not installed a plain print does.
    try:
        import rich.console  # noqa: F401
    except ImportError:
        rich = types.ModuleType("rich")
        console = types.ModuleType("rich.console")

        class Console:
            def print(self, *args, **kwargs):
                print(*args, file=sys.stderr)

            def status(self, *args, **kwargs):
                import contextlib
                return contextlib.nullcontext()

        console.Console = Console
        rich.console = console
        sys.modules["rich"] = rich
        sys.modules["rich.console"] = console


def read_ply(path, torch):
    """The vertex table of a binary little-endian PLY of float properties: {name: (N,) tensor}, N."""
    with open(path, "rb") as f:
        raw = f.read()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    names, n = [], 0
    for line in raw[:end].decode("ascii").splitlines():
        if line.startswith("element vertex"):
            n = int(line.split()[2])
        elif line.startswith("property float"):
            names.append(line.split()[2])
    data = torch.frombuffer(bytearray(raw[end:end + 4 * n * len(names)]), dtype=torch.float32).reshape(n, len(names))
    return {name: data[:, i] for i, name in enumerate(names)}, n


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("gsplat_src")
    ap.add_argument("export_dir")
    ap.add_argument("--iters", type=int, default=50)
    ap.add_argument("--warmup", type=int, default=10)
    a = ap.parse_args()

    os.environ.setdefault("BUILD_3DGS", "1")
    os.environ.setdefault("NUM_CHANNELS", "3")
    os.environ.setdefault("TORCH_CUDA_ARCH_LIST", "9.0")
    os.environ.setdefault("MAX_JOBS", str(os.cpu_count() or 8))
    os.environ.setdefault("TORCH_EXTENSIONS_DIR", "/tmp/geogs_gsplat_jit")
    sys.path.insert(0, os.path.abspath(a.gsplat_src))
    stub_missing_console()
    import torch

    t0 = time.time()
    from gsplat import rasterization
    from gsplat.cuda._backend import _C
    if _C is None:
        sys.exit("gsplat_side_by_side: gsplat's CUDA extension did not build")
    build_s = time.time() - t0
    print(f"gsplat imported (JIT build / load {build_s:.0f} s), torch {torch.__version__}, "
          f"{torch.cuda.get_device_name(0)}", file=sys.stderr)

    rows = json.load(open(os.path.join(a.export_dir, "rows.json")))["rows"]
    dev = torch.device("cuda")
    lrs = {"means": 1.6e-4, "sh": 2.5e-3 / 20, "scales": 5e-3, "quats": 1e-3, "opacities": 0.05}
    scenes = {}
    out = []

    def timed(fn):
        ms = []
        e0, e1 = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
        for it in range(a.warmup + a.iters):
            e0.record()
            fn()
            e1.record()
            torch.cuda.synchronize()
            if it >= a.warmup:
                ms.append(e0.elapsed_time(e1))
        ms.sort()
        return ms[len(ms) // 2]

    for r in rows:
        if r["ply"] not in scenes:
            v, n = read_ply(os.path.join(a.export_dir, r["ply"]), torch)
            sh = torch.zeros((n, 16, 3), dtype=torch.float32)
            sh[:, 0, :] = torch.stack([v["f_dc_0"], v["f_dc_1"], v["f_dc_2"]], 1)
            # f_rest is channel-major (3, 15) per Gaussian, as 3DGS writes it.
            sh[:, 1:, :] = torch.stack([v[f"f_rest_{k}"] for k in range(45)], 1).reshape(n, 3, 15).transpose(1, 2)
            scenes[r["ply"]] = {
                "means": torch.stack([v["x"], v["y"], v["z"]], 1),
                "quats": torch.stack([v[f"rot_{k}"] for k in range(4)], 1),
                "scales": torch.stack([v[f"scale_{k}"] for k in range(3)], 1),
                "opacities": v["opacity"].clone(),
                "sh": sh,
            }
        s = scenes[r["ply"]]
        params = {k: x.to(dev).contiguous().requires_grad_(True) for k, x in s.items()}
        W, H = r["w"], r["h"]
        viewmat = torch.tensor(r["T_cam_world"], dtype=torch.float32, device=dev).reshape(1, 4, 4)
        K = torch.tensor([[r["fx"], 0, r["cx"]], [0, r["fy"], r["cy"]], [0, 0, 1]], dtype=torch.float32,
                         device=dev).reshape(1, 3, 3)

        def render():
            img, _, meta = rasterization(params["means"], params["quats"], torch.exp(params["scales"]),
                                         torch.sigmoid(params["opacities"]), params["sh"], viewmat, K, W, H,
                                         sh_degree=3, packed=False)
            return img, meta

        with torch.no_grad():
            img0, meta0 = render()
            visible = int((meta0["radii"] > 0).any(-1).sum().item()) if meta0["radii"].dim() > 2 else \
                int((meta0["radii"] > 0).sum().item())
            g = torch.Generator(device=dev).manual_seed(7)
            target = (img0 + 0.05 * torch.randn(img0.shape, device=dev, generator=g)).clamp(0, 1)
            dimg = torch.sign(img0 - target) / img0.numel()

        state = {}

        def fwd():
            state["img"], _ = render()

        fwd_ms = timed(fwd)

        def bwd_only():
            img, _ = render()
            torch.cuda.synchronize()
            return img

        # Backward alone: the forward outside the timed region, then the image's backward.
        ms = []
        e0, e1 = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
        for it in range(a.warmup + a.iters):
            img = bwd_only()
            e0.record()
            img.backward(dimg)
            e1.record()
            torch.cuda.synchronize()
            for p in params.values():
                p.grad = None
            if it >= a.warmup:
                ms.append(e0.elapsed_time(e1))
        ms.sort()
        bwd_ms = ms[len(ms) // 2]

        opt = torch.optim.Adam([{"params": [params[k]], "lr": lrs[k]} for k in params], eps=1e-15, fused=True)

        def step():
            img, _ = render()
            loss = (img - target).abs().mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        step_ms = timed(step)
        row = {"camera": r["camera"], "w": W, "h": H, "n": r["n"], "visible_ours": r["visible"],
               "visible_gsplat": visible, "ours_fwd_ms": r["ours_fwd_ms"], "gsplat_fwd_ms": round(fwd_ms, 4),
               "ours_bwd_ms": r["ours_bwd_ms"], "gsplat_bwd_ms": round(bwd_ms, 4),
               "ours_step_ms": r["ours_step_ms"], "gsplat_step_ms": round(step_ms, 4)}
        out.append(row)
        print(f"done {r['camera']} {W}x{H} N={r['n']}", file=sys.stderr)
        del params, opt, state
        torch.cuda.empty_cache()

    print(f"\nours vs gsplat on {torch.cuda.get_device_name(0)} (ms, median of {a.iters} after {a.warmup}; "
          f"gsplat {os.environ.get('GSPLAT_COMMIT', '')})")
    print(f"{'camera':7s} {'res':>9s} {'N':>8s} | {'visible ours/gsplat':>19s} | {'fwd ours':>8s} {'gsplat':>7s} | "
          f"{'bwd ours':>8s} {'gsplat':>7s} | {'step ours':>9s} {'gsplat':>7s}")

    def f(x):
        return f"{x:8.3f}" if isinstance(x, (int, float)) else f"{'-':>8s}"

    for x in out:
        print(f"{x['camera']:7s} {x['w']:4d}x{x['h']:<4d} {x['n']:8d} | {x['visible_ours']:9d}/{x['visible_gsplat']:<9d} | "
              f"{f(x['ours_fwd_ms'])} {x['gsplat_fwd_ms']:7.3f} | {f(x['ours_bwd_ms'])} {x['gsplat_bwd_ms']:7.3f} | "
              f" {f(x['ours_step_ms'])} {x['gsplat_step_ms']:7.3f}")
    print(json.dumps({"bench": "gsplat_side_by_side", "device": torch.cuda.get_device_name(0),
                      "torch": torch.__version__, "gsplat_build_s": round(build_s, 1), "rows": out}))


if __name__ == "__main__":
    main()
