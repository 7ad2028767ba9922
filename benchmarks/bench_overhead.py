"""What a taplab tap costs beyond the bare physics, part by part.

One gentle tap of the reference pack (``refpack``, pack 1, at ``--modulus``) is timed as the
current taps deck renders it, and as that deck with one of taplab's additions taken out:

- ``taplab``: the deck as shipped (moving cell, comoving fluid, modulated overburden, checks);
- ``nested``: the same forces written as before 2026-12-16, each referencing the variables
  ``v_acell``/``v_vcell``, which reference ``v_tt`` (LIGGGHTS re-evaluates every referenced
  variable at every step and rounds it to 15 digits);
- ``walls_at_rest``: no ``fix move/mesh`` (the comoving terms still act);
- ``no_comoving``: the cell moves, but gravity is constant, there is no cell drag and the
  overburden is not modulated;
- ``bare``: ``refpack.bare_deck``, the physics alone (walls at rest, no fluid terms, no
  checks, one ``run`` of the same steps).

Every variant runs the same steps from the same restart (the relaxation is fixed to its
minimum checks, so that no variant stops earlier than another); best of ``--repeats``,
interleaved. The variants change the physics (except ``nested``): they are cost probes, not
scenes. Costs are ratios to ``bare`` measured in the same call; absolute seconds on a shared
machine vary 4x from day to day.

    .venv/bin/python benchmarks/bench_overhead.py --work /work/runs/stiffness

Writes ``benchmarks/out/overhead.json``. Runs (or reuses) the reference pack at the modulus
first: ~10 min when it is not in ``--work``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import bench_stiffness
import refpack

OUT = Path(__file__).parent / "out"
STAGE = refpack.PREFIX + 1  # the gentle stage (after the control's null taps)


def fixed_relaxation(text: str) -> str:
    """The deck with its relaxation stopped after the minimum checks, quiet or not."""
    return re.sub(r'^(if "\$\{nchk_tap\} >= \d+) && \$\{ke\} < \S+"', r'\1"', text, flags=re.M)


def nested(text: str) -> str:
    """The comoving forces as they were written before: references to v_acell, v_vcell, v_tt."""
    from taplab.workflow.deck import PHASE_TIME

    out, expr = [], {}
    for line in text.splitlines():
        m = re.match(r"variable (acell|vcell) equal (.*)$", line)
        if m:
            expr[m.group(1)] = m.group(2)
            if m.group(1) == "acell":
                out.append("variable tt equal (step-${s0})*dt")
            out.append(f"variable {m.group(1)} equal " + m.group(2).replace(PHASE_TIME, "v_tt"))
            continue
        if re.match(r"variable (geff|flid) equal", line) and "acell" in expr:
            line = line.replace(f"({expr['acell']})", "v_acell")
        elif line.startswith("variable fcell equal") and "vcell" in expr:
            line = line.replace(f"({expr['vcell']})", "v_vcell")
        out.append(line.replace("variable nlid equal ${nlid0}", "variable nlid equal count(lid)"))
    return "\n".join(out) + "\n"


def walls_at_rest(text: str) -> str:
    """The deck without the mesh's motion."""
    return re.sub(r"^(fix vib all move/mesh .*|unfix vib)$", "", text, flags=re.M)


def no_comoving(text: str) -> str:
    """The deck with constant gravity, no cell drag and an unmodulated overburden."""
    g = re.search(r"^fix grav all gravity (\S+) vector", text, flags=re.M).group(1)
    lid = re.search(r"^variable flid equal (\S+/v_nlid)$", text, flags=re.M)
    text = text.replace("fix grav all gravity v_geff vector 0 0 -1",
                        f"fix grav all gravity {g} vector 0 0 -1")
    text = re.sub(r"^(fix cdrag all addforce .*|unfix cdrag)$", "", text, flags=re.M)
    if lid:
        text = re.sub(r"^variable flid equal .*\(.*$", f"variable flid equal {lid.group(1)}",
                      text, flags=re.M)
    return text


def segment_deck(run: Path) -> tuple[str, Path]:
    """The current taps deck of the run's first gentle tap (no dumps), and its segment."""
    from taplab.workflow import deck
    from taplab.workflow.derived import protocol_of

    proto = protocol_of(json.loads((run / "params.json").read_text()), str(run))
    sdir = sorted((run / "stages").glob(f"{STAGE:02d}-*"))[0]
    seg = sdir / "seg0000"
    old = (seg / "deck.in").read_text()
    a = int(re.search(r"# Taps (\d+)\.\.", old).group(1))
    rel = re.search(r"^read_restart\s+(\S+)", old, flags=re.M).group(1)
    # rendered with the tap's contacts kept, as the shipped probes keep them (the contact
    # computes are defined), then without the dump commands themselves (their I/O is not
    # what is measured)
    text = deck.render_taps(proto, STAGE, a, a, rel, [], [a], 1)
    return re.sub(r'^if "[^"]*" then "write_dump .*$', "", text, flags=re.M), seg


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="reference run directories (kept)")
    ap.add_argument("--modulus", type=float, default=1e8, help="the probe's modulus [Pa]")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()

    run = bench_stiffness.run_dir(args.work, 1, args.modulus)
    if not refpack.is_complete(run):
        bench_stiffness.run_all(args.work, 6.0, [args.modulus], refpack.GENTLE, 1, 1)
    text, seg = segment_deck(run)
    tap = fixed_relaxation(text)
    steps = _steps(tap)
    decks = {"taplab": tap, "nested": nested(tap), "walls_at_rest": walls_at_rest(tap),
             "no_comoving": no_comoving(tap), "bare": refpack.bare_deck(tap, steps)}
    best = refpack.time_decks(seg, decks, args.repeats)
    n = json.loads((run / "summary.json").read_text())["n_particles"]
    result = {"youngs_modulus_pa": args.modulus, "n_particles": n, "steps": steps,
              "particle_steps": steps * n, "repeats": args.repeats, "seconds": best,
              "ratio_to_bare": {k: v / best["bare"] for k, v in best.items()}}
    OUT.mkdir(exist_ok=True)
    (OUT / "overhead.json").write_text(json.dumps(result, indent=1))
    print(f"one gentle tap, {n} beads, {steps} steps ({steps * n:.3g} particle-steps):")
    for k, v in result["ratio_to_bare"].items():
        print(f"  {k:14s} x{v:.2f} bare")


def _steps(deck_text: str) -> int:
    """Steps of the one-tap deck with fixed relaxation: every drive run plus the checks."""
    runs = [int(x) for x in re.findall(r"^run (\d+) post no$", deck_text, flags=re.M)]
    drive = re.findall(r'if "\$\{ncyc\} < (\d+)"', deck_text)
    check = re.search(r'if "\$\{nchk_tap\} >= (\d+)"', deck_text)
    per_period = runs[0]
    return per_period * sum(int(c) for c in drive) + runs[-1] * int(check.group(1))


if __name__ == "__main__":
    main()
