#!/usr/bin/python3
"""Writes the golden fixtures of ipress's tests into tests/fixtures/ (dev-time only).

Needs Debian's python3-torch, python3-torchaudio, python3-torchvision, python3-scipy
(`IPRESS_WITH_PYTHON=1 scripts/install-deps.sh`); run with Debian's /usr/bin/python3. The fixtures are committed; the C++ tests
read them and never run Python. Each area lives in scripts/golden/<area>.py and exposes
generate(out_dir); run all areas or name some: scripts/make_golden.py [area ...].
"""
import importlib
import os
import pathlib
import sys

AREAS = ["core", "audio", "eval", "models_ast", "diffusion", "models_resnet"]  # one module per area in scripts/golden/


def main(argv):
    root = pathlib.Path(__file__).resolve().parent
    sys.path.insert(0, str(root))
    out_dir = root.parent / "tests" / "fixtures"
    out_dir.mkdir(parents=True, exist_ok=True)
    areas = argv[1:] or AREAS
    for area in areas:
        if area not in AREAS:
            sys.exit(f"make_golden: unknown area '{area}' (known: {', '.join(AREAS)})")
        try:
            module = importlib.import_module(f"golden.{area}")
        except ModuleNotFoundError as e:
            if e.name == f"golden.{area}":
                print(f"make_golden: area '{area}' has no generator yet, skipped")
                continue
            raise
        print(f"make_golden: {area}")
        module.generate(out_dir)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main(sys.argv))
