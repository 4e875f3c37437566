"""Every misuse case of issue 10, run through the real command line: the table in docs/reliability.md.

    python benchmarks/misuse.py                    # this checkout
    PYTHONPATH=/path/to/old/checkout python benchmarks/misuse.py --label before

Each case is one ``lqa`` command in a fresh folder. The table gives the exit
code, whether a Python traceback was printed, and the message (the first
line of standard error that says what is wrong, shortened). Signal cases
start a long run, send the signal once the first rows are written, and report
the exit code and run.json's status.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"
BASE = "world { size 10 x 10 }\ntype A\ntype B\nplace 5 A random\n"

MODEL_CASES = {
    "`where ring >= 1e400`": "type L { valence 2 }\nplace 5 L random\nL^n + L -> L^(n+1) where ring >= 1e400\n",
    "`shape circle 1e400`": "type A { shape circle 1e400 }\n",
    "`shape circle 1e308`": "type A { shape circle 1e308 }\nplace 1 A random\n",
    "`size 1e400 x 1e400`": "world { size 1e400 x 1e400 }\ntype A\nplace 3 A random\n",
    "400-digit place count": "type A\nplace " + "9" * 400 + " A random\n",
    "400-digit exponent": "type L { valence 2 }\nL^(" + "9" * 400 + "n) + L -> L^(n+1)\n",
    "`shape circle 1e-9`, `place 2 A at (0,0)`": "type A { shape circle 1e-9 }\nplace 2 A at (0,0)\n",
    "empty file": "",
    "`mass 1e400`": BASE.replace("type A", "type A { mass 1e400 }"),
    "NaN friction (`1e400/1e400`)": BASE.replace("type A", "type A { friction 1e400/1e400 }"),
    "`dt 1e-320`": "world { dt 1e-320 }\ntype A\nplace 3 A random\n",
    "20-digit `iterations`": "world { iterations 99999999999999999999 }\ntype A\nplace 3 A random\n",
    "NaN size": "world { size 1e400/1e400 x 10 }\ntype A\nplace 3 A random\n",
    "`bond spring 1e30`": "world { size 10 x 10 }\ntype L { valence 2; bond spring 1e30 0.5 }\n"
                          "place 30 L random\nL^n + L -> L^(n+1)\n",
    "`bond spring 10000` (the limit)": "world { size 10 x 10 }\ntype L { valence 2; bond spring 10000 0.5 }\n"
                                       "place 30 L random\nL^n + L -> L^(n+1)\n",
    "`brownian 1e308`": "world { size 10 x 10; brownian 1e308 }\ntype A\nplace 5 A random\n",
    "`A -> B @ 1e400`, `B -> A @ 1e400`": BASE + "A -> B @ 1e400\nB -> A @ 1e400\n",
    "`10**20` count in a rule": "world { size 10 x 10 }\ntype A\ntype B\nplace 5 A random\n"
                                "A + 100000000000000000000 B -> A + 100000000000000000000 A\n",
    "`substeps 10**30`": "world { substeps 1" + "0" * 30 + " }\ntype A\nplace 3 A random\n",
    "sensor and bond (`valence 2; sensor 1.5`)": "world { size 10 x 10 }\ntype L { valence 2; sensor 1.5 }\n"
                                                  "place 30 L random\nL^n + L -> L^(n+1)\n",
    "`A -> T`, T larger, more than fits": "world { size 10 x 10 }\ntype A { shape circle 0.2 }\n"
                                          "type T { shape circle 1.2 }\nplace 200 A random\nA -> T @ 5\n",
    "a single triangle that fits upright": "world { size 2.8 x 2.8 }\ntype A { shape triangle 1.5 }\n"
                                           "place 1 A random\n",
    "form feed in a comment": "type A # a \x0c comment\ntype A\n",
    "`\\u2028` in a comment": "type A # a \u2028 comment\ntype A\n",
    "invalid UTF-8": b"type A\ntype \xff\n",
}

DECAY = str(MODELS / "decay.lqa")
CLI_CASES = {f"`--{k}`": ["run", DECAY, "--time", "1", "--out", "o", "--quiet", f"--{k.split()[0]}",
                          k.split()[1]] for k in (
    "time nan", "time inf", "time 1e400", "dt nan", "dt 2", "dt inf", "every nan", "every inf", "seed -5",
    "time 1e-300", "iterations 0", "threads 3", "threads 2")}
CLI_CASES.update({
    "`--out` a file": ["run", DECAY, "--time", "1", "--quiet", "--out", "afile"],
    "`--out` under a file": ["run", DECAY, "--time", "1", "--quiet", "--out", "afile/sub"],
    "`--out` unwritable (`/proc/x`)": ["run", DECAY, "--time", "1", "--quiet", "--out", "/proc/x"],
    "`--snapshot` unwritable": ["run", DECAY, "--time", "1", "--quiet", "--out", "o", "--snapshot", "/proc/x.png"],
    "`--snapshot` in a missing folder": ["run", DECAY, "--time", "1", "--quiet", "--out", "o",
                                         "--snapshot", "nofolder/x.png"],
    "`--movie` in a missing folder": ["run", DECAY, "--time", "1", "--quiet", "--out", "o",
                                      "--movie", "nofolder/x.gif"],
    "existing run folder": ["run", DECAY, "--time", "1", "--quiet", "--out", "done"],
    "existing run folder, `--force`": ["run", DECAY, "--time", "1", "--quiet", "--out", "done2", "--force"],
    "`plot` on a truncated run.json": ["plot", "truncated"],
    "`stats` on a truncated run.json": ["stats", "truncated"],
    "`plot` on a binary counts.csv": ["plot", "binary"],
    "`stats` on a binary counts.csv": ["stats", "binary"],
    "`stats` on runs of two models": ["stats", "done", "other"],
})


def lqa(args: list[str], cwd: Path, timeout: float = 60) -> tuple[str, str]:
    env = dict(os.environ)
    try:
        p = subprocess.run([sys.executable, "-m", "lqa", *args], cwd=cwd, env=env, capture_output=True,
                           text=True, timeout=timeout, errors="replace")
    except subprocess.TimeoutExpired:
        return f"hangs (> {timeout:g} s)", ""
    tb = " **traceback**" if "Traceback" in p.stderr else ""
    lines = [ln.strip() for ln in p.stderr.splitlines() if ln.strip()]
    said = next((ln for ln in lines if "error: " in ln), None) or next(
        (ln for ln in lines if ": " in ln and not ln.startswith(("File ", "^", "hint", "usage"))),
        lines[-1] if lines else (p.stdout.strip().splitlines() or [""])[-1])
    if p.returncode < 0:
        said = f"killed by {signal.Signals(-p.returncode).name}: {lines[-1] if lines else ''}"
    return f"{p.returncode}{tb}", said.replace("|", "\\|")[:150]


def prepare(d: Path) -> None:
    (d / "afile").write_text("x")
    for name in ("done", "done2", "truncated", "binary"):
        lqa(["run", DECAY, "--time", "2", "--quiet", "--out", name], d)
    lqa(["run", str(MODELS / "bimolecular.lqa"), "--time", "2", "--quiet", "--out", "other"], d)
    js = d / "truncated" / "run.json"
    js.write_text(js.read_text()[:200])
    (d / "binary" / "counts.csv").write_bytes(b"t,A\n\x00\xff\xfe\x00")


def signal_case(d: Path, sig: str, when: str) -> tuple[str, str]:
    """Send a signal during start-up (just after launch) or once rows are written; exit code, run.json status."""
    out = d / f"sig-{sig}-{when}"
    p = subprocess.Popen([sys.executable, "-m", "lqa", "run", str(MODELS / "varela.lqa"), "--time", "300",
                          "--out", out.name, "--quiet"], cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    if when == "start-up":
        time.sleep(0.6)
    else:
        t0 = time.time()
        while time.time() - t0 < 60 and not ((out / "counts.csv").exists()
                                              and len((out / "counts.csv").read_text().splitlines()) > 2):
            time.sleep(0.1)
    p.send_signal(getattr(signal, sig))
    _, err = p.communicate(timeout=60)
    status = json.loads((out / "run.json").read_text()).get("status") if (out / "run.json").exists() else "no run.json"
    tb = ", **traceback**" if "Traceback" in err else ""
    return f"{p.returncode}{tb}", f"run.json: {status}"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--label", default="after")
    args = ap.parse_args()
    import lqa as pkg

    print(f"<!-- {args.label}: lqa from {Path(pkg.__file__).parent} -->")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        print(f"| Model ({args.label}) | `lqa check` | `lqa run --time 1` | message |\n|---|---|---|---|")
        for i, (name, text) in enumerate(MODEL_CASES.items()):
            f = d / "m.lqa"
            f.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
            rc_check, said_check = lqa(["check", str(f)], d, 30)
            rc_run, said_run = lqa(["run", str(f), "--time", "1", "--quiet", "--out", f"r{i}"], d, 30)
            said = (said_check if not rc_check.startswith("0") else said_run).replace(str(d) + "/", "")
            print(f"| {name} | {rc_check} | {rc_run} | {said} |")
        prepare(d)
        print(f"\n| Command line ({args.label}) | exit | message |\n|---|---|---|")
        for name, cmd in CLI_CASES.items():
            rc, said = lqa(cmd, d)
            print(f"| {name} | {rc} | {said.replace(str(d) + '/', '')} |")
        print(f"\n| Signal ({args.label}) | exit | record |\n|---|---|---|")
        for sig in ("SIGINT", "SIGTERM", "SIGHUP"):
            for when in ("start-up", "running"):
                rc, what = signal_case(d, sig, when)
                print(f"| {sig} during {when} | {rc} | {what} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
