"""DRM-Net per-frame latency on CPU: onnxruntime variants against eager PyTorch, in one run.

    .venv/bin/python benchmarks/bench_drm.py [--threads 2] [--repeats 50] [--model models/drm.safetensors]
        [--json models/latency.json]

Prints median and 90th-percentile latency of one 320x240 network pass (input prepared beforehand), per
backend and onnxruntime setting (graph optimisation level, intra-op threads, opset), each as a ratio to
eager torch measured in the same run, then the whole ``Reliability`` call on an 848x480 frame (prepare,
network, bilinear upsampling, validity mask), with and without the weight file's native refinement
(``glaresim.drm.refine``: three box filters and a logistic, at 848x480 and at its 424x240 fit size).
Last, int8 (``Reliability(precision='int8')``, ``int8_onnx_bytes``) against float, interleaved run by run
so both see the same load: the network pass and the whole call, each int8 row with its ratio to float.
Target: <= 5 ms per frame with onnxruntime on 2 cores (the paper: 6.5 ms on a Jetson Orin Nano GPU).
Then the glass head (issue 42, ``glaresim.drm.glass``) beside DRM-Net in the same run, interleaved round by
round: the network pass at 320x240 and the whole ``GlassHead`` / ``Reliability`` call on 320x240 and 848x480
frames, and what the glass head adds to DRM-Net (goal: at most 5 ms more). ``--glass PATH`` times a trained
glass head, else a randomly initialised ``GlassNet`` (the output says which); ``--glass-only`` runs that
section alone.
Weights do not change the cost; without shipped weights a randomly initialised network is timed.
``--json`` also writes every row (``glaresim.drm.card.LATENCY_SCHEMA``), with the machine, for
``glaresim drm card --latency``; rows marked ``card`` are the ones the model card shows.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch


def _time(fn: Callable[[], object], repeats: int, warmup: int = 5) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    samples.sort()
    return statistics.median(samples), samples[int(0.9 * (len(samples) - 1))]


def _interleaved(fns: dict[str, Callable[[], object]], repeats: int,
                 warmup: int = 5) -> list[tuple[str, float, float, float]]:
    """(name, median ms, p90 ms, median of per-round ratios to the first fn) with the fns run in turn,
    round by round, so a change in the machine's load hits all of them alike."""
    from pipeline.runtime import interleaved_samples_ms

    samples = interleaved_samples_ms(fns, repeats, warmup)
    base = samples[next(iter(fns))]
    rows = []
    for name, ms in samples.items():
        ratio = statistics.median(a / b for a, b in zip(ms, base, strict=True))
        ms = sorted(ms)
        rows.append((name, statistics.median(ms), ms[int(0.9 * (len(ms) - 1))], ratio))
    return rows


def _section(title: str, rows: list[tuple], card: set[str] | None = None, ratio_to: str | None = None) -> dict:
    """A titled table of (name, median ms, p90 ms, ratio) rows for the JSON report; the ratio is to the first
    row unless ``ratio_to`` names what else; ``card``: the names (spaces collapsed) the model card shows
    (None: all)."""
    named = [(" ".join(str(n).split()), m, p, r) for n, m, p, r in rows]  # the sweep pads names to columns
    section = {"title": title, "rows": [{"name": n, "median_ms": round(m, 3), "p90_ms": round(p, 3),
                                         "ratio": round(r, 3), "card": card is None or n in card}
                                        for n, m, p, r in named]}
    if ratio_to is not None:
        section["ratio_to"] = ratio_to
    return section


def main() -> None:
    import onnxruntime as ort

    from glaresim.drm import DRMNet, Reliability, int8_onnx_bytes, load_model, onnx_bytes
    from glaresim.drm.weights import default_model_path
    from glaresim.frame import Frame, Intrinsics

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="intra-op threads (default 2 cores)")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--model", type=Path, default=None, help="weight file (default: shipped, else random)")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here (for `drm card --latency`)")
    parser.add_argument("--glass", type=Path, default=None,
                        help="glass-head weight file (default: models/glass.safetensors if it exists, else random)")
    parser.add_argument("--glass-only", action="store_true", help="time only the glass head beside DRM-Net")
    args = parser.parse_args()

    path = args.model or default_model_path()
    if path.exists():
        model, info = load_model(path)
        source = f"{info.path} (sha256 {info.sha256[:12]})"
        refinement = info.refinement
    else:
        torch.manual_seed(0)
        model, source = DRMNet().eval(), "random initialisation (no weight file)"
        refinement = None
    torch.set_num_threads(args.threads)
    x = torch.rand(1, 5, 240, 320)
    xn = x.numpy()
    print(f"DRM-Net latency, 1 x 5 x 240 x 320, {args.threads} threads, {args.repeats} repeats; weights: {source}")
    import os

    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    sections: list[dict] = []
    print(f"torch {torch.__version__}, onnxruntime {ort.__version__}, {os.cpu_count()} CPUs, load average {load}")

    sections.append(_glass_section(model, args))
    if args.glass_only:
        _write_json(args, sections, source, path, load)
        return
    rows = []
    with torch.inference_mode():
        rows.append((f"torch eager threads {args.threads}", *_time(lambda: model(x), args.repeats)))
        torch.set_num_threads(1)
        rows.append(("torch eager threads 1", *_time(lambda: model(x), args.repeats)))
        torch.set_num_threads(args.threads)
    levels = {
        "disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
        "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
        "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
        "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
    }
    for opset in (13, 17):
        data = onnx_bytes(model, opset=opset)
        for name, level in levels.items():
            for threads, spin in sorted({(1, True), (args.threads, True), (args.threads, False)}):
                so = ort.SessionOptions()
                so.graph_optimization_level = level
                so.intra_op_num_threads = threads
                so.inter_op_num_threads = 1
                so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
                if not spin:
                    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
                sess = ort.InferenceSession(data, so, providers=["CPUExecutionProvider"])
                label = f"ort opset {opset} opt {name:<8} threads {threads}{'' if spin else ' nospin'}"
                rows.append((label, *_time(lambda s=sess: s.run(None, {"input": xn}), args.repeats)))
    int8 = int8_onnx_bytes(model)
    for threads in sorted({1, args.threads}):
        so = ort.SessionOptions()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.intra_op_num_threads = threads
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        sess = ort.InferenceSession(int8, so, providers=["CPUExecutionProvider"])
        label = f"ort opset 17 int8 opt all threads {threads} nospin"
        rows.append((label, *_time(lambda s=sess: s.run(None, {"input": xn}), args.repeats)))
    base = rows[0][1]
    print(f"\n{'backend':<42} {'median ms':>10} {'p90 ms':>8} {'vs torch':>9}")
    for name, med, p90 in rows:
        print(f"{name:<42} {med:>10.2f} {p90:>8.2f} {med / base:>8.2f}x")
    t = args.threads
    card_rows = {f"torch eager threads {t}", "torch eager threads 1", f"ort opset 17 opt all threads {t}",
                 f"ort opset 17 opt all threads {t} nospin", "ort opset 17 opt all threads 1",
                 f"ort opset 17 int8 opt all threads {t} nospin", "ort opset 17 int8 opt all threads 1 nospin"}
    sections.append(_section("Network pass, 1 x 5 x 240 x 320 (input prepared beforehand)",
                             [(n, m, p, m / base) for n, m, p in rows], card_rows))

    h, w = 480, 848
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 8.0, (h, w)).astype(np.float32)
    depth[rng.random((h, w)) < 0.1] = 0.0
    frame = Frame(depth_m=depth, intrinsics=Intrinsics.from_hfov(w, h, 89.0),
                  rgb=rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
    from glaresim.drm.infer import frame_input, native_reliability

    print(f"\nwhole Reliability call on a {w}x{h} frame (prepare + network + upsample + mask):")
    c = model.config
    full = [
        ("frame_input alone (NumPy/OpenCV)", *_time(lambda: frame_input(frame, frame, c.norm, c.input_hw),
                                                    args.repeats)),
        ("native_reliability alone", *_time(lambda: native_reliability(xn[0, 0], depth, c.norm), args.repeats)),
    ]
    for backend, threads in (("torch", args.threads), ("torch", 1), ("onnxruntime", args.threads),
                             ("onnxruntime", 1)):
        rel = Reliability(model=model, backend=backend, threads=threads, refine=False)
        full.append((f"{backend} threads {threads}", *_time(lambda r=rel: r(frame, frame), args.repeats)))
    if refinement is not None:
        r_native = native_reliability(xn[0, 0], depth, c.norm)
        full.append(("native refinement alone", *_time(lambda: refinement.apply(r_native, depth), args.repeats)))
        small_d, small_r = np.ascontiguousarray(depth[::2, ::2]), np.ascontiguousarray(r_native[::2, ::2])
        full.append(("native refinement alone at 424x240",
                     *_time(lambda: refinement.apply(small_r, small_d), args.repeats)))
        rel = Reliability(model=model, backend="onnxruntime", threads=args.threads, refine=refinement)
        full.append((f"onnxruntime threads {args.threads} + refinement",
                     *_time(lambda r=rel: r(frame, frame), args.repeats)))
    for name, med, p90 in full:
        print(f"{name:<42} {med:>10.2f} {p90:>8.2f} {med / full[2][1]:>8.2f}x")
    sections.append(_section(f"Whole Reliability call on a {w}x{h} frame (prepare + network + upsample + mask)",
                             [(n, m, p, m / full[2][1]) for n, m, p in full[2:] + full[:2]]))

    print("\nint8 against float, interleaved (ratio: median over rounds of int8 / float in the same round):")
    print(f"{'variant':<42} {'median ms':>10} {'p90 ms':>8} {'vs float':>9}")
    x_real = frame_input(frame, frame, c.norm, c.input_hw)
    for threads in sorted({args.threads, 1}, reverse=True):
        rels = {p: Reliability(model=model, backend="onnxruntime", threads=threads, refine=False, precision=p)
                for p in ("float", "int8")}
        groups = [{f"network {p} threads {threads}": (lambda r=r: r.predict_input(torch.from_numpy(x_real)))
                   for p, r in rels.items()},
                  {f"whole call {w}x{h} {p} threads {threads}": (lambda r=r: r(frame, frame))
                   for p, r in rels.items()}]
        if refinement is not None:
            rels = {p: Reliability(model=model, backend="onnxruntime", threads=threads, refine=refinement,
                                   precision=p) for p in ("float", "int8")}
            groups.append({f"whole call + refinement {p} threads {threads}": (lambda r=r: r(frame, frame))
                           for p, r in rels.items()})
        measured = []
        for fns in groups:
            measured += _interleaved(fns, args.repeats)
            for name, med, p90, ratio in measured[-len(fns):]:
                print(f"{name:<42} {med:>10.2f} {p90:>8.2f} {ratio:>8.2f}x")
        sections.append(_section(f"int8 against float, run in turn round by round, {threads} "
                                 f"thread{'s' * (threads > 1)}", measured, ratio_to="float in the same rounds"))
    _write_json(args, sections, source, path, load)


def _glass_section(model: torch.nn.Module, args: argparse.Namespace) -> dict:
    """The glass head beside DRM-Net (both onnxruntime, ``args.threads`` threads, no spinning, as the sources
    run), interleaved round by round; prints the table and what the glass head adds."""
    from glaresim.drm import Reliability
    from glaresim.drm.glass import GlassHead, GlassNet, default_glass_path, glass_input
    from glaresim.frame import Frame, Intrinsics
    from pipeline.runtime import interleaved_samples_ms

    glass_path = args.glass or default_glass_path()
    if args.glass is not None or glass_path.exists():
        head = GlassHead.load(glass_path, backend="onnxruntime", threads=args.threads)
        glass_source = f"{head.info.path.name} (sha256 {head.info.sha256[:12]})"
    else:
        torch.manual_seed(0)
        head = GlassHead(model=GlassNet(), backend="onnxruntime", threads=args.threads)
        glass_source = "random initialisation (no glass weight file: the cost is the same)"
    drm = Reliability(model=model, backend="onnxruntime", threads=args.threads, refine=False, calibrate=False)
    params = sum(p.numel() for p in head.model.parameters())
    print(f"\nglass head ({params} parameters; weights: {glass_source}) beside DRM-Net, onnxruntime, "
          f"{args.threads} threads, interleaved:")
    rng = np.random.default_rng(1)
    xd = rng.random((1, 5, 240, 320), dtype=np.float32)
    c = head.model.config
    xg = glass_input(rng.random((240, 320, 3), dtype=np.float32), rng.uniform(0.3, 8.0, (240, 320)).astype(np.float32),
                     c.norm)[None]
    fns = {"DRM-Net network 320x240": lambda: drm.predict_input(torch.from_numpy(xd)),
           "glass network 320x240": lambda: head.predict_input(xg)}
    for w, h in ((320, 240), (848, 480)):
        depth = rng.uniform(0.3, 8.0, (h, w)).astype(np.float32)
        depth[rng.random((h, w)) < 0.1] = 0.0
        frame = Frame(depth_m=depth, intrinsics=Intrinsics.from_hfov(w, h, 89.0),
                      rgb=rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
        fns[f"DRM-Net call {w}x{h}"] = lambda f=frame: drm(f)
        fns[f"glass call {w}x{h}"] = lambda f=frame: head(f)
    samples = interleaved_samples_ms(fns, args.repeats, 5)
    rows = []
    print(f"{'variant':<42} {'median ms':>10} {'p90 ms':>8} {'vs DRM':>9}")
    for name, ms in samples.items():
        base = samples[name.replace("glass", "DRM-Net", 1)] if name.startswith("glass") else ms
        ratio = statistics.median(a / b for a, b in zip(ms, base, strict=True))
        srt = sorted(ms)
        rows.append((name, statistics.median(srt), srt[int(0.9 * (len(srt) - 1))], ratio))
        print(f"{name:<42} {rows[-1][1]:>10.2f} {rows[-1][2]:>8.2f} {ratio:>8.2f}x")
    for kind in ("network 320x240", "call 320x240", "call 848x480"):
        drm_ms = statistics.median(samples[f"DRM-Net {kind}"])
        glass_ms = statistics.median(samples[f"glass {kind}"])
        print(f"{kind}: DRM-Net {drm_ms:.2f} ms; DRM-Net + glass head {drm_ms + glass_ms:.2f} ms: the glass head "
              f"adds {glass_ms:.2f} ms (goal <= 5 ms)")
    return _section(f"Glass head beside DRM-Net, onnxruntime, {args.threads} threads, interleaved (weights: "
                    f"{glass_source})", rows, ratio_to="DRM-Net's same row in the same rounds")


def _write_json(args: argparse.Namespace, sections: list[dict], source: str, path: Path, load: str) -> None:
    import os

    import onnxruntime as ort

    from glaresim.drm.card import LATENCY_SCHEMA

    if args.json is not None:
        import datetime
        import json
        import platform

        cpu = platform.processor() or platform.machine()
        try:
            cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                       if line.startswith("model name"))
        except (OSError, StopIteration):
            pass
        report = {"schema": LATENCY_SCHEMA, "command": "benchmarks/bench_drm.py " + " ".join(sys.argv[1:]),
                  "machine": {"date": datetime.date.today().isoformat(), "cpu": cpu, "cpus": os.cpu_count(),
                              "load_average": load, "torch": torch.__version__, "onnxruntime": ort.__version__,
                              "threads": args.threads, "repeats": args.repeats,
                              "weights": source.replace(str(path.parent) + "/", "")},
                  "targets": ["issue 20: the network <= 5 ms at 320x240 with 2 threads; the whole Reliability "
                              "call at 848x480 <= 8 ms", "issue 42: the glass head at most 5 ms more than "
                              "DRM-Net at 320x240"],
                  "sections": sections}
        args.json.write_text(json.dumps(report, indent=1) + "\n")
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
