"""BENCHMARK.md quotes the command that wrote it, not always the one that writes docs/benchmark/."""
import json
from pathlib import Path

from rover_cosim import benchmark
from rover_cosim.benchmark import command_line
from rover_cosim.cli import build_parser

COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "benchmark" / "results.json"


def _command(*argv):
    args = build_parser().parse_args(["benchmark", *argv])
    return command_line(out=args.out, scenarios=args.scenario, controllers=args.controller, paths=args.path,
                        stop_time=args.stop_time, fmt=args.format, dpi=args.dpi)


def test_the_command_names_what_changes_the_report_in_one_order():
    assert _command() == "rover-cosim benchmark"
    assert _command("--workers", "2", "--cache", "/tmp/c", "--timeout", "9") == "rover-cosim benchmark"
    assert _command("--path", "II", "--out", "my dir", "--scenario", "noise,nominal", "--stop-time", "2.50") == \
        "rover-cosim benchmark --out 'my dir' --scenario noise,nominal --path II --stop-time 2.5"


def test_a_report_written_elsewhere_quotes_its_own_command():
    results = json.loads(COMMITTED.read_text())
    assert results["generated_by"] == "rover-cosim benchmark"
    text = benchmark.render_markdown({**results, "generated_by": "rover-cosim benchmark --out /tmp/b --path II"})
    block = text.split("```sh\n", 1)[1].split("\n```", 1)[0]
    assert block == "rover-cosim benchmark --out /tmp/b --path II"
    assert "writes docs/benchmark/" not in text.split("## ", 1)[0]
