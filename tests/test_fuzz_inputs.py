"""Random and mutated inputs are either accepted and valid, or refused naming field, value, range.

Protocol documents are generated as data (mutations of the shipped ``tiny`` protocol: values
replaced, keys dropped or invented, tables replaced by scalars) written out as TOML, and as
text (characters and lines of ``tiny.toml`` cut, repeated or replaced). Every option of the
subcommands is given random strings. The answer must be a valid protocol / exit code 0, or an
:class:`InputError` / exit code 2 with a one-line message, never another exception.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from taplab.workflow import diskspace, protocol, render_all, runner, store
from taplab.workflow.cli import main
from taplab.workflow.errors import InputError

TINY_TEXT = protocol.shipped()["tiny"].read_text()
TINY = tomllib.loads(TINY_TEXT)

#: examples per property: enough to reach every field of tiny.toml a few times (it has ~20
#: leaves) while keeping the file under ~30 s on a shared core
FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

# ----------------------------------------------------------------------- TOML writing
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        text = repr(v)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}"
                               for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """A document as TOML: one ``key = value`` line per top-level key, tables inline."""
    return "".join(f"{json.dumps(str(k))} = {_toml_value(v)}\n" for k, v in doc.items())


# ----------------------------------------------------------------------- strategies
SCALARS = st.one_of(
    st.integers(min_value=-2**70, max_value=2**70),
    st.sampled_from([2**63, -2**63 - 1, 10**400, 0, 1, -1]),  # TOML integers are unbounded
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e-3, max_value=1e-3),
    st.booleans(),
    st.text(st.characters(exclude_categories=("Cs",)), max_size=10),
    st.sampled_from(["all", "none", "last", "every:0", "every:3", "log:2", "log:1e30",
                     "log:nan", "list:1,2", "list:0", "list:", "all+pairs", "+pairs", "sine",
                     "square", "water", "dry", "1 1 *", "auto", "0 0 0", "prepare",
                     "compact", "gentle", "reset"]),
)
VALUES = st.one_of(SCALARS, st.lists(SCALARS, max_size=3),
                   st.dictionaries(st.text(max_size=5), SCALARS, max_size=2))


def _paths(node, prefix=()):
    """Every (path, container) of a document: a path is a tuple of keys and list indices."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


@st.composite
def mutated(draw) -> dict:
    doc = copy.deepcopy(TINY)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _get(doc, path[:-1]), path[-1]
        op = draw(st.sampled_from(["set", "set", "set", "drop", "invent", "stage"]))
        if op == "set":
            parent[key] = draw(VALUES)
        elif op == "drop":
            del parent[key]
        elif op == "invent" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = draw(SCALARS)
        elif op == "stage" and isinstance(doc.get("stages"), list):
            kind = draw(st.sampled_from(["prepare", "compact", "gentle", "reset", "shake"]))
            doc["stages"].insert(draw(st.integers(0, len(doc["stages"]))), {"kind": kind})
    return doc


@st.composite
def mutated_text(draw) -> str:
    lines = TINY_TEXT.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["cut", "repeat", "replace", "chars"]))
        if op == "cut":
            del lines[i]
        elif op == "repeat":
            lines.insert(i, lines[i])
        elif op == "replace":
            lines[i] = draw(st.text(max_size=20))
        else:
            a = draw(st.integers(0, len(lines[i])))
            lines[i] = lines[i][:a] + draw(st.text(max_size=4)) + lines[i][a + 1:]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------- the property
def _check_refusal(err: InputError) -> None:
    text = str(err)
    assert err.field and err.field in text
    assert err.allowed and err.allowed in text
    assert repr(err.value) in text
    assert "\n" not in text.strip() or "TOML" in text  # one line (a TOML parse error quotes)


def _check_accepted(found: list) -> None:
    for label, proto in found:
        # the run directory is runs/NAME-HASH[/LABEL]: it must be a usable path
        out = Path("/nonexistent") / runner.default_out(proto.name, [proto.run_hash()])
        assert not (out / label).exists() and "/" not in label
        # what a run does with an accepted protocol before LIGGGHTS starts must work
        json.dumps(store.jsonable(proto.as_dict()), allow_nan=False)
        assert len(proto.run_hash()) == 16
        files = render_all.render(proto)
        assert "cell.stl" in files
        assert diskspace.estimate(proto).total_bytes > 0


def _read(tmp_path: Path, text: str) -> None:
    path = tmp_path / "p.toml"
    path.write_text(text, errors="surrogatepass")
    try:
        found = protocol.read_variants(str(path))
    except InputError as err:
        _check_refusal(err)
    else:
        _check_accepted(found)


def _tiny_with(stage: int, **changes) -> dict:
    doc = copy.deepcopy(TINY)
    doc["stages"][stage].update(changes)
    return doc


@FUZZ
@given(doc=mutated())
# once a traceback or a hang: an integer beyond float range, a log schedule of 1e30 points
# per decade, a name or a sweep value that cannot name a directory
@example(doc=_tiny_with(2, amplitude_m=10**400))
@example(doc=_tiny_with(2, taps=10**400))
@example(doc=_tiny_with(2, keep_contacts="log:1e30"))
@example(doc={**TINY, "name": "a\x00b"})
@example(doc={**TINY, "sweep": {"description": ["a/b"]}})
@example(doc={**TINY, "": 1})
def test_mutated_protocol_documents(tmp_path, doc):
    _read(tmp_path, to_toml(doc))


@FUZZ
@given(text=mutated_text())
def test_mutated_protocol_text(tmp_path, text):
    _read(tmp_path, text)


@FUZZ
@given(doc=st.dictionaries(st.sampled_from(["name", "scene", "stages", "sweep", "x"]),
                           VALUES, max_size=4))
def test_random_protocol_documents(tmp_path, doc):
    _read(tmp_path, to_toml(doc))


@FUZZ
@given(text=mutated_text())
def test_run_refuses_what_the_protocol_reader_refuses(tmp_path, capsys, text):
    # only refused documents: an accepted one would start LIGGGHTS
    path = tmp_path / "p.toml"
    path.write_text(text, errors="surrogatepass")
    try:
        protocol.read_variants(str(path))
    except InputError as err:
        field = err.field
    else:
        assume(False)
    out = tmp_path / "r"
    rc, err_text = _cli(["run", str(path), "--out", str(out), "--quiet"], capsys)
    assert rc == 2 and field in err_text and "Traceback" not in err_text
    assert not out.exists()


def test_the_toml_writer_round_trips_the_tiny_protocol(tmp_path):
    assert tomllib.loads(to_toml(TINY)) == TINY
    _read(tmp_path, to_toml(TINY))


# ----------------------------------------------------------------------- command line
#: option values that are always refused, by option (numbers out of range, not numbers).
#: "--" because argparse (CPython 3.11) turns "--np=--" into an empty list, not a string.
NOT_NUMBERS = ["nan", "inf", "-inf", "", "x", "1,2", "-", "0x"]
BAD = {
    "deck": {"--np": ["0", "-3", "1.5", "--", *NOT_NUMBERS]},
    "run": {"--np": ["0", "-1", "2.0", "--", *NOT_NUMBERS],
            "--liggghts": ["/nonexistent/liggghts"]},
    "model": {"--dsigma": ["0", "-1", "1e400", *NOT_NUMBERS], "--sigma0": ["0", "-2", "nan"],
              "--mu": ["0", "-1", "inf"], "--times": ["-1", "3,1", "", "nan", "a"],
              "--level": ["0", "1", "nan", "2"], "--nodes": ["0", "1", "65", "-4", "x"],
              "--rtol": ["0", "-1", "nan"], "--clock": ["hours"]},
    "contacts": {"--friction": ["0", "-1", "nan"], "--youngs-modulus": ["0", "-5", "nan"],
                 "--poisson": ["0.5", "-1", "nan"], "--history-size": ["-1", "x"],
                 "--n-particles": ["0", "-7"], "--coulomb-tolerance": ["-0.5", "2", "nan"],
                 "--columns": ["", "id", "pos"], "--kind": ["atom"]},
    "fit": {"--wavelength": ["0", "-1", "nan"], "--refractive-index": ["0", "0.5", "nan"],
            "--L-over-lstar": ["0", "1", "nan"], "--probe-height": ["0", "1", "7", "nan"],
            "--probe-thickness": ["0", "-1", "nan"], "--wall-margin": ["-5", "nan"],
            "--displacement-scale": ["0", "-1", "nan", "kelvin"], "--method": ["cubic"],
            "--stage": ["nosuch"], "--clock": ["hours"]},
    "render": {"--tap": ["-1", "99", "x"], "--taps": ["5:1", "x", "1:2:3:4", "a:b"],
               "--fps": ["0", "-1", "nan"], "--size": ["0x0", "100000x100000", "x", "800"],
               "--clip-at": ["nan", "-0.5", "2"], "--min-force": ["-1", "nan"],
               "--scene": ["nosuch"], "--field": ["nosuch"], "--clip": ["w"]},
    "report": {"--scene-size": ["0", "-5", "100000", "x"]},
}
#: other values tried beside the bad one: they may or may not be valid
ANY_VALUE = st.one_of(st.sampled_from(["0", "1", "0.5", "-1", "nan", "1e300", "", "x"]),
                      st.text(st.characters(exclude_categories=("Cs",),
                                            exclude_characters="\x00"), max_size=6))


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    rc = main(argv)
    return rc, capsys.readouterr().err


@st.composite
def bad_options(draw, command: str) -> list[str]:
    table = BAD[command]
    opt = draw(st.sampled_from(sorted(table)))
    args = [opt, draw(st.sampled_from(table[opt]))]
    others = [o for o in sorted(table) if o != opt and o != "--liggghts"]
    for other in draw(st.lists(st.sampled_from(others), unique=True, max_size=2)
                      if others else st.just([])):
        args += [other, draw(ANY_VALUE)]
    # "--opt=value": a value starting with '-' must not be taken for an option
    return [f"{args[i]}={args[i + 1]}" for i in range(0, len(args), 2)]


def _assert_refused(rc: int, err: str, command: str, argv: list[str]) -> None:
    assert rc == 2, f"taplab {' '.join(argv)} returned {rc}: {err}"
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    # our own message ("taplab CMD: error: ...") or argparse's ("taplab CMD: error: argument")
    assert last.startswith(f"taplab {command}: error: "), err


@pytest.fixture(scope="module")
def dump_file(tmp_path_factory) -> Path:
    """A file that exists but is not a dump: the file check must pass, the parse refuse."""
    path = tmp_path_factory.mktemp("dump") / "pairs_1.dump"
    path.write_text("ITEM: TIMESTEP\n")
    return path


@FUZZ
@given(data=st.data())
def test_cli_deck_run_model_contacts_refuse_bad_options(tmp_path, capsys, data, dump_file):
    command = data.draw(st.sampled_from(["deck", "run", "model", "contacts"]))
    opts = data.draw(bad_options(command))
    base = {
        "deck": ["deck", "tiny", "--out", str(tmp_path / "d")],
        # refused before LIGGGHTS starts: every draw holds a bad --np or --liggghts
        "run": ["run", "tiny", "--out", str(tmp_path / "r"), "--quiet"],
        "model": ["model", "--dsigma", "0.05"],
        "contacts": ["contacts", str(dump_file), "--friction", "0.5",
                     "--youngs-modulus", "1e7", "--poisson", "0.25"],
    }[command]
    argv = base + opts
    rc, err = _cli(argv, capsys)
    _assert_refused(rc, err, command, argv)
    if command == "run":
        assert not (tmp_path / "r" / "stages").exists()


@pytest.mark.liggghts
@settings(FUZZ, max_examples=30)
@given(data=st.data())
def test_cli_fit_render_report_refuse_bad_options(tiny_run, tmp_path, capsys, data):
    # 30 draws: every option of the three commands has ~3 bad values; each refusal reads
    # run.h5 (~0.2 s)
    command = data.draw(st.sampled_from(["fit", "render", "report"]))
    opts = data.draw(bad_options(command))
    extra = {"fit": ["--no-figures"], "render": ["--vtk-only", "--vtk", str(tmp_path / "v")],
             "report": ["--no-scenes", "--out", str(tmp_path / "r.html")]}[command]
    argv = [command, str(tiny_run), *extra, *opts]
    rc, err = _cli(argv, capsys)
    _assert_refused(rc, err, command, argv)


@pytest.mark.parametrize("argv", [
    ["deck", "/", "--out", "{tmp}/d"],                   # a directory for a protocol file
    ["deck", "tiny", "--out", "{tmp}/file/d"],           # an --out below a plain file
    ["model", "--dsigma", "0.05", "--out", "{tmp}/file/x.json"],
    ["run", "{tmp}/missing.toml", "--quiet"],
    ["contacts", "{tmp}/missing.dump", "--friction", "0.5", "--youngs-modulus", "1e7",
     "--poisson", "0.25"],
    ["fit", "{tmp}/norun"], ["render", "{tmp}/norun"], ["report", "{tmp}/norun"],
    ["deck"], ["model"], ["nosuchcommand"],
])
def test_cli_bad_paths_and_missing_arguments(tmp_path, capsys, argv):
    (tmp_path / "file").write_text("")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, err = _cli(argv, capsys)
    assert rc == 2 and "Traceback" not in err and "error:" in err.strip().splitlines()[-1]


def test_liggghts_of_another_version_or_not_liggghts_is_refused(tmp_path, capsys):
    # stand-ins print a banner like the real binary's; the real 3.8 cannot be another version
    old = tmp_path / "liggghts-3.7"
    old.write_text("#!/bin/sh\necho 'LIGGGHTS (Version LIGGGHTS-PUBLIC 3.7.0, compiled "
                   "2017-09-12)'\n")
    other = tmp_path / "lammps"
    other.write_text("#!/bin/sh\necho 'LAMMPS (2 Aug 2023)'\n")
    for exe in (old, other):
        exe.chmod(0o755)
    out = tmp_path / "r"
    rc, err = _cli(["run", "tiny", "--out", str(out), "--quiet", "--liggghts", str(old)],
                   capsys)
    assert rc == 2 and "LIGGGHTS 3.7.0" in err and "not supported" in err and "3.8" in err
    rc, err = _cli(["run", "tiny", "--out", str(out), "--quiet", "--liggghts", str(other)],
                   capsys)
    assert rc == 2 and "does not look like LIGGGHTS" in err and "Traceback" not in err
    assert not out.exists()  # refused before the run directory is touched
