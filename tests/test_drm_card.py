"""The model card's latency section: bench_drm.py's JSON report read by ``glaresim drm card --latency``."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from glaresim.cli import main
from glaresim.drm.card import LATENCY_SCHEMA, check_latency_report, model_card

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_drm.py"


def _bench_module():
    spec = importlib.util.spec_from_file_location("bench_drm", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _report() -> dict:
    """A report as bench_drm.py writes it: two sections from its own ``_section``."""
    bench = _bench_module()
    network = bench._section("Network pass", [("torch eager threads 2", 80.0, 90.0, 1.0),
                                               ("ort opset 13 opt basic    threads 2", 14.0, 15.0, 0.175),
                                               ("ort opset 17 opt all      threads 2", 12.5, 13.25, 0.15625)],
                             {"torch eager threads 2", "ort opset 17 opt all threads 2"})
    whole = bench._section("Whole call", [("onnxruntime threads 2", 24.0, 26.0, 1.0)])
    int8 = bench._section("int8", [("network float", 7.0, 7.5, 1.0), ("network int8", 6.3, 6.6, 0.9)],
                          ratio_to="float in the same rounds")
    return {"schema": LATENCY_SCHEMA, "command": "benchmarks/bench_drm.py --json x.json",
            "machine": {"date": "2026-12-24", "cpu": "Test CPU", "cpus": 2, "load_average": "0.1, 0.2, 0.3",
                        "torch": "2.x", "onnxruntime": "1.x", "weights": "drm.safetensors"},
            "targets": ["issue 20: the network <= 5 ms"], "sections": [network, whole, int8]}


def test_card_shows_the_marked_rows_of_each_section_with_their_ratios() -> None:
    assert "Latency per backend" not in model_card(None)  # opt-in
    card = model_card(None, latency=check_latency_report(_report()))
    assert "## Latency per backend" in card
    assert "run 2026-12-24 on Test CPU (2 CPUs" in card
    assert "| variant | median ms | p90 ms | vs torch eager threads 2 |" in card
    assert "| torch eager threads 2 | 80.00 | 90.00 | 1.00x |" in card
    assert "| ort opset 17 opt all threads 2 | 12.50 | 13.25 | 0.16x |" in card  # names' padding collapsed
    assert "opt basic" not in card  # in the report, not marked for the card
    assert "| onnxruntime threads 2 | 24.00 | 26.00 | 1.00x |" in card  # a section without marks: all rows
    assert "| variant | median ms | p90 ms | vs float in the same rounds |\n|---|---|---|---|\n" \
           "| network float | 7.00 | 7.50 | 1.00x |\n| network int8 | 6.30 | 6.60 | 0.90x |" in card
    assert card.rstrip().endswith("- issue 20: the network <= 5 ms")


def test_check_latency_report_names_the_source_and_the_problem() -> None:
    with pytest.raises(ValueError, match=r"x\.json is not a benchmarks/bench_drm\.py --json report \(schema "
                                         r"'glaresim.eval/1', expected 'glaresim.bench_drm/1'\)"):
        check_latency_report({"schema": "glaresim.eval/1"}, "x.json")
    bad = _report()
    del bad["sections"][1]["rows"][0]["p90_ms"]
    with pytest.raises(ValueError, match=r"a row of section 'Whole call' lacks name/median_ms/p90_ms/ratio"):
        check_latency_report(bad)


def test_cli_card_with_latency(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    latency = tmp_path / "latency.json"
    latency.write_text(json.dumps({"schema": "something else"}))
    out = tmp_path / "card.md"
    assert main(["drm", "card", "--no-model", "--latency", str(latency), "--out", str(out)]) == 2
    assert "latency.json is not a benchmarks/bench_drm.py --json report" in capsys.readouterr().err
    assert not out.exists()
    latency.write_text("{")
    assert main(["drm", "card", "--no-model", "--latency", str(latency), "--out", str(out)]) == 2
    assert "latency.json: cannot read latency.json" in capsys.readouterr().err


def test_shipped_card_is_what_its_shipped_inputs_give(tmp_path: Path) -> None:
    """models/MODEL_CARD.md is `glaresim drm card` of the files beside it (weights, eval report, latency report,
    notes): a figure changed by hand, or an input changed without rewriting the card, fails here."""
    models = Path(__file__).resolve().parents[1] / "models"
    inputs = [models / n for n in ("drm.safetensors", "eval.json", "latency.json", "card-notes.md")]
    if not all(p.exists() for p in inputs):
        pytest.skip("no shipped weights and card inputs in models/")
    out = tmp_path / "models" / "MODEL_CARD.md"
    (tmp_path / "models" / "reliability_diagram.png").parent.mkdir(parents=True)
    (tmp_path / "models" / "reliability_diagram.png").write_bytes((models / "reliability_diagram.png").read_bytes())
    assert main(["drm", "card", "--model", str(inputs[0]), "--eval", str(inputs[1]), "--latency", str(inputs[2]),
                 "--notes", str(inputs[3]), "--out", str(out)]) == 0

    def body(text: str) -> list[str]:  # the date the card was written is the one line allowed to differ
        return [line for line in text.splitlines() if not line.startswith("- written by glaresim")]

    assert body(out.read_text()) == body((models / "MODEL_CARD.md").read_text())
