"""Seeded mutations of .xodr documents, and one load of each under a deadline.

``python tests/opendrive/xodr_fuzz.py [--cases N] [--seed S] [--maps DIR]`` prints the outcome
classes and the slowest cases; ``test_fuzz.py`` runs a few hundred in CI.
"""
from __future__ import annotations

import math
import signal
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lxml import etree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from xodr_samples import document, geometry, lane, road, section, tee_junction

import hmpc_env.road.network  # noqa: F401  (to_network's highway-env, imported before any deadline can cut an import short)
from hmpc_env.road.opendrive import OpenDriveError, load_xodr
from hmpc_env.road.opendrive.geometry import Arc, Line, ParamPoly3, Segment, Spiral, poly3

EXTREMES = ("1e-300", "-1e-300", "-1e308", "1e308", "1e6", "-1e6", "1e12", "nan", "inf", "-inf", "-1", "-100",
            "0", "1e-12", "3.5e9", "2147483648", "-2147483649", "99999999999999999999", "0x10", "", " ", "1,5")
ID_ATTRS = ("id", "elementId", "incomingRoad", "connectingRoad", "from", "to", "junction")
LOCATION = ("road", "lane", "geometry", "element")


def base_maps() -> dict[str, str]:
    """Small maps covering every shape, several sections, links, a junction and speeds."""
    w = '<width sOffset="0" a="3.5" b="0" c="0" d="0"/>'
    marks = '<roadMark sOffset="0" type="broken" laneChange="both"/><roadMark sOffset="20" type="solid"/>'
    shapes = _chain(("<line/>", Line()), ('<arc curvature="0.02"/>', Arc(0.02)),
                    ('<spiral curvStart="0.02" curvEnd="-0.01"/>', Spiral(0.02, -0.01, 20.0)),
                    ('<poly3 a="0" b="0" c="0.001" d="0"/>', poly3(0, 0, 0.001, 0, 20.0)),
                    ('<paramPoly3 aU="0" bU="20" cU="0" dU="0" aV="0" bV="0" cV="1" dV="0" pRange="normalized"/>',
                     ParamPoly3((0, 20, 0, 0), (0, 0, 1, 0), True, 20.0)))
    secs = (section(0.0, left=lane(1, w, marks=marks), right=lane(-1, w, marks=marks) + lane(-2, w, kind="shoulder"))
            + section(50.0, left=lane(1, w, link='<predecessor id="1"/>'),
                      right=lane(-1, w, link='<predecessor id="-1"/>', extra='<speed sOffset="0" max="50" unit="km/h"/>')))
    types = '<type s="0" type="town"><speed max="30" unit="mph"/></type>'
    offset = '<laneOffset s="0" a="0.2" b="0" c="0" d="0"/>'
    shaped = document(road("1", 100, shapes, secs, types=types, offset=offset))
    pair = document(road("1", 100, geometry("<line/>", 100), link='<successor elementType="road" elementId="2" '
                                                                  'contactPoint="start"/>'),
                    road("2", 50, geometry('<arc curvature="-0.01"/>', 50, x=100),
                         link='<predecessor elementType="road" elementId="1" contactPoint="end"/>'))
    return {"shapes.xodr": shaped, "pair.xodr": pair, "tee.xodr": tee_junction(),
            "tee_infer.xodr": tee_junction(infer_left=True), "tee_lht.xodr": tee_junction(rule="LHT")}


def _chain(*shapes, length: float = 20.0) -> str:
    """Geometries of ``length`` each, every one starting where the one before ends."""
    x = y = hdg = 0.0
    out = []
    for k, (xml, shape) in enumerate(shapes):
        out.append(geometry(xml, length, x=x, y=y, hdg=hdg, s=k * length))
        ex, ey, eh = Segment(k * length, x, y, hdg, length, shape).evaluate(np.array([length]))
        x, y, hdg = float(ex[0]), float(ey[0]), float(eh[0])
    return "".join(out)


def real_maps(folder: Path | None, max_bytes: int = 30_000) -> dict[str, str]:
    if folder is None:
        return {}
    return {p.name: p.read_text() for p in sorted(folder.glob("*.xodr")) if p.stat().st_size <= max_bytes}


# ---- mutations ----------------------------------------------------------------------------
READ = {"header", "road", "link", "predecessor", "successor", "type", "speed", "planView", "geometry", "line", "arc",
        "spiral", "poly3", "paramPoly3", "lanes", "laneOffset", "laneSection", "left", "center", "right", "lane",
        "width", "border", "roadMark", "junction", "connection", "laneLink"}


def _elements(root) -> list:
    """The elements below the root; those the reader reads, when the document has any."""
    els = [el for el in root.iter() if isinstance(el.tag, str) and el is not root]
    read = [el for el in els if el.tag in READ]
    return read or els


class _Nothing(LookupError):
    """The document has nothing this mutation applies to (an earlier one removed it)."""


def _pick(rng, items):
    if not len(items):
        raise _Nothing
    return items[int(rng.integers(len(items)))]


def _numeric_attrs(root) -> list[tuple]:
    out = []
    for el in _elements(root):
        for k, v in el.attrib.items():
            try:
                float(v)
            except ValueError:
                continue
            out.append((el, k))
    return out


def m_number(root, rng) -> str:
    el, k = _pick(rng, _numeric_attrs(root))
    v = _pick(rng, EXTREMES)
    el.set(k, v)
    return f"<{el.tag}> {k}={v!r}"


def m_scale(root, rng) -> str:
    """A number multiplied by a huge or tiny factor (negative lengths included)."""
    el, k = _pick(rng, _numeric_attrs(root))
    f = _pick(rng, (-1.0, 1e6, -1e6, 1e-6, 1e300, -1e300, 1e-300))
    v = repr(float(el.get(k)) * f)
    el.set(k, v)
    return f"<{el.tag}> {k}*={f:g} -> {v}"


def m_delete_attr(root, rng) -> str:
    el = _pick(rng, [e for e in _elements(root) if e.attrib])
    k = _pick(rng, list(el.attrib))
    del el.attrib[k]
    return f"<{el.tag}> -{k}"


def m_ids(root, rng) -> str:
    holders = [(el, k) for el in _elements(root) for k in el.attrib if k in ID_ATTRS]
    el, k = _pick(rng, holders)
    others = [e.get(k2) for e, k2 in holders if k2 == k and e.get(k2) != el.get(k)]
    choice = rng.integers(4)
    if choice == 0 and others:
        v = _pick(rng, others)  # swapped with another element's id
    elif choice == 1:
        v = "dangling"
    elif choice == 2:
        v = _pick(rng, ("1e9", "-1e9", "2147483648", "-1e308", "1e-300", "0", "-0", "1.5"))
    else:
        v = _pick(rng, ("-1", "1", "-2", "2", "3"))
    el.set(k, v)
    return f"<{el.tag}> {k}={v!r}"


def m_duplicate(root, rng) -> str:
    el = _pick(rng, _elements(root))
    parent = el.getparent()
    copies = int(_pick(rng, (1, 1, 2, 50)))
    for _ in range(copies):
        parent.insert(parent.index(el), etree.fromstring(etree.tostring(el)))
    return f"<{el.tag}> x{copies + 1}"


def m_remove(root, rng) -> str:
    el = _pick(rng, _elements(root))
    el.getparent().remove(el)
    return f"-<{el.tag}>"


def m_lanes(root, rng) -> str:
    """Many lanes (or one with a huge id) in one lane group."""
    groups = [g for g in root.iter("left", "right") if len(g)]
    if not groups:
        return m_number(root, rng)
    g = _pick(rng, groups)
    sign = 1 if g.tag == "left" else -1
    template = g[0]
    if rng.integers(2):
        n = int(_pick(rng, (200, 2000)))
        for i in range(n):
            c = etree.fromstring(etree.tostring(template))
            c.set("id", str(sign * (len(g) + 1 + i)))
            g.append(c)
        return f"<{g.tag}> +{n} lanes"
    c = etree.fromstring(etree.tostring(template))
    v = _pick(rng, ("1000000", "2147483647", "1e12", "1e308"))
    c.set("id", v if sign > 0 else "-" + v)
    g.append(c)
    return f"<{g.tag}> lane id {c.get('id')}"


MUTATIONS: tuple[Callable, ...] = (m_number, m_number, m_number, m_scale, m_delete_attr, m_ids, m_ids, m_duplicate,
                                   m_remove, m_lanes)


def mutate(text: str, rng: np.random.Generator) -> tuple[str, str]:
    """One to three mutations of ``text``, or a truncation; returns (text, what was done)."""
    if rng.random() < 0.08:
        cut = int(rng.integers(1, len(text)))
        return text[:cut], f"truncated at {cut}"
    root = etree.fromstring(text.encode())
    done = []
    for _ in range(int(rng.integers(1, 4))):
        try:
            done.append(_pick(rng, MUTATIONS)(root, rng))
        except _Nothing:
            done.append("(nothing to mutate)")
    return etree.tostring(root, encoding="unicode"), "; ".join(done)


# ---- one case -----------------------------------------------------------------------------
class Deadline(Exception):
    pass


@contextmanager
def deadline(seconds: float):
    """Raise :class:`Deadline` in the main thread after ``seconds`` (SIGALRM; Unix)."""
    def fire(signum, frame):
        raise Deadline(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


@dataclass
class Outcome:
    kind: str  # "ok" | "opendrive_error" | "bad_error" (unnamed location) | "untyped" | "hang"
    seconds: float
    detail: str


def names_location(err: OpenDriveError, file: str) -> bool:
    """The error names the file and where in it: an element (road, lane, geometry...), or for
    malformed XML the line."""
    if err.file != file:
        return False
    return err.element is not None or err.road is not None or err.lane is not None or err.line is not None


def run_case(file: str, text: str, limit: float = 1.0) -> Outcome:
    """Load ``text`` as ``file`` and convert it to a network, within ``limit`` seconds."""
    t = time.perf_counter()
    try:
        with deadline(limit):
            m = load_xodr(file, text)
            m.to_network()
    except Deadline as e:
        return Outcome("hang", time.perf_counter() - t, str(e))
    except OpenDriveError as e:
        kind = "opendrive_error" if names_location(e, file) else "bad_error"
        return Outcome(kind, time.perf_counter() - t, str(e))
    except Exception as e:  # noqa: BLE001 - any other type is what the fuzzer looks for
        return Outcome("untyped", time.perf_counter() - t, f"{type(e).__name__}: {e}"[:300])
    return Outcome("ok", time.perf_counter() - t, "")


def cases(n: int, seed: int, maps: dict[str, str]):
    """``n`` mutated documents: (case number, file name, description, text)."""
    rng = np.random.default_rng(seed)
    names = sorted(maps)
    for i in range(n):
        name = names[i % len(names)]
        text, what = mutate(maps[name], rng)
        yield i, f"m{i}_{name}", what, text


def main(argv=None) -> int:
    import argparse
    from collections import Counter

    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--maps", type=Path, default=None)
    ap.add_argument("--limit", type=float, default=1.0)
    args = ap.parse_args(argv)
    maps = base_maps() | real_maps(args.maps)
    counts: Counter = Counter()
    slow = []
    for i, file, what, text in cases(args.cases, args.seed, maps):
        out = run_case(file, text, args.limit)
        counts[out.kind] += 1
        slow.append((out.seconds, file, what))
        if out.kind in ("untyped", "hang", "bad_error"):
            print(f"{out.kind:8s} {file}: {what}\n         {out.detail}")
    print(dict(counts))
    for sec, file, what in sorted(slow, reverse=True)[:5]:
        print(f"{sec * 1000:8.1f} ms {file}: {what}")
    return 0 if math.isclose(counts["untyped"] + counts["hang"] + counts["bad_error"], 0) else 1


if __name__ == "__main__":
    sys.exit(main())
