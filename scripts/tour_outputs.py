"""Run the README tour in an empty folder and print the sha256 of every mesh it writes.

A refactoring that must not change behaviour (issue #14) is checked by running this
before and after and diffing the two listings::

    .venv/bin/python scripts/tour_outputs.py > before.txt   # on the old commit
    .venv/bin/python scripts/tour_outputs.py > after.txt    # on the new one
    diff before.txt after.txt

Provenance sidecars (they record versions and times), pictures and HTML reports (they
embed the renderer's and the time's bytes) are listed by name only.
"""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BY_NAME_ONLY = {".json", ".png", ".html", ".log", ".txt"}


def main() -> int:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- tour:start -->\s*```bash\n(.*?)```\s*<!-- tour:end -->", text, re.S).group(1)
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run(["bash", "-euo", "pipefail", "-c", block], cwd=tmp, env=env,
                           capture_output=True, text=True)
        if r.returncode:
            sys.stderr.write(r.stderr[-3000:])
            return r.returncode
        for path in sorted(Path(tmp).rglob("*")):
            if not path.is_file():
                continue
            rel = path.relative_to(tmp)
            if path.suffix in BY_NAME_ONLY or ".cardiomesh" in path.name:
                print(f"{'-' * 64}  {rel}")
            else:
                print(f"{hashlib.sha256(path.read_bytes()).hexdigest()}  {rel}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
