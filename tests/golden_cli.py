"""The fixed set of CLI commands whose outputs are kept as golden files (tests/golden/).

Why: issue 13 reorganises the package without changing behaviour. The outputs of these
commands were recorded before anything moved (commit recorded in tests/golden/README.md);
``tests/test_golden_cli.py`` runs them again and requires the files to be identical byte for
byte. Regenerate only for an intended change of results, with ``python tests/golden_cli.py``
from the repository root, and say why in the commit message.

Sizes are reduced so that the whole set runs in well under a minute (the FMU build of the
co-simulation case included).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

GOLDEN = Path(__file__).resolve().parent / "golden"

#: name -> (arguments, files the command writes, relative to its working folder). A
#: ``{dir}`` in the arguments is the working folder. The ``cosim`` case first writes the
#: standard system with ``system`` (its FMUs are built on the way).
CASES = {
    "deterministic": (["deterministic", "--t-end", "12", "--dt-output", "0.1",
                       "--output", "{dir}/deterministic.csv"], ["deterministic.csv"]),
    "linearize": (["linearize", "--t-end", "60", "--dt-output", "0.5",
                   "--output", "{dir}/linearize.csv"], ["linearize.csv"]),
    "linearize_cumulant4": (["linearize", "--method", "cumulant4", "--t-end", "20",
                             "--dt-output", "0.5", "--output", "{dir}/cumulant4.csv"],
                            ["cumulant4.csv"]),
    "montecarlo": (["montecarlo", "--samples", "192", "--seed", "7", "--t-end", "6",
                    "--dt-output", str(4 / 28), "--threads", "2", "--progress", "off",
                    "--output", "{dir}/montecarlo.csv"], ["montecarlo.csv"]),
    "stability": (["stability", "--t-end", "30", "--dt", "1", "--output",
                   "{dir}/stability.csv"], ["stability.csv"]),
    "cosim": (["cosim", "{dir}/system.ssp", "--t-end", "3", "--step", "0.02", "--no-progress",
               "--output", "{dir}/cosim.csv"], ["cosim.csv"]),
    "sweep_el": (["sweep", "--method", "el", "--param", "V=2:4:3", "--clearance", "1.5",
                  "--t-end", "40", "--dt-output", str(7 / 28), "--progress", "off",
                  "--out", "{dir}/sweep"], ["sweep/sweep.csv"]),
}

SYSTEM = ["system", "--out", "{dir}/system.ssp", "--t-end", "3"]

# wall times and paths in the printed summaries differ from run to run
_VOLATILE = re.compile(r"(?<=in |d, )\d+(\.\d+)?(e[-+]?\d+)? s\b|(?<=\s)/\S+")


def _args(args, folder: Path) -> list[str]:
    return [a.replace("{dir}", str(folder)) for a in args]


def run_case(name: str, folder: Path, main) -> tuple[int, str]:
    """Run case ``name`` in ``folder`` with the CLI's ``main``; return (exit code, stdout
    with wall times and paths masked). Its files are then in ``folder``."""
    import contextlib
    import io

    folder.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        if name == "cosim":
            code = main(_args(SYSTEM, folder))
            if code != 0:
                return code, buf.getvalue()
            buf.truncate(0)
            buf.seek(0)
        code = main(_args(CASES[name][0], folder))
    return code, _VOLATILE.sub("<v>", buf.getvalue())


def record() -> None:  # pragma: no cover - run by hand
    import shutil
    import subprocess
    import tempfile

    from building_sway.cli import main

    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=GOLDEN.parent).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        for name, (_, files) in CASES.items():
            work = Path(tmp) / name
            code, out = run_case(name, work, main)
            dest = GOLDEN / name
            if dest.exists():
                shutil.rmtree(dest)
            dest.mkdir(parents=True)
            for f in files:
                shutil.copyfile(work / f, dest / Path(f).name)
            (dest / "exit_code").write_text(f"{code}\n")
            (dest / "stdout.txt").write_text(out)
            print(f"{name}: exit {code}, {', '.join(files)}")
    (GOLDEN / "README.md").write_text(
        "# Golden outputs of the CLI\n\n"
        "Recorded by `python tests/golden_cli.py` (the commands are in that file) at commit\n"
        f"`{commit}`, before the package was reorganised (issue 13). They are regression\n"
        "data, not independent references: they pin behaviour across refactoring, and\n"
        "`tests/test_golden_cli.py` requires every file to be identical byte for byte.\n")


if __name__ == "__main__":  # pragma: no cover
    sys.path.insert(0, str(GOLDEN.parents[1]))
    record()
