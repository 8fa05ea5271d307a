"""Small .xodr documents written by the tests themselves, and the sample maps: those shipped in
the package, and extra ones from $HMPC_MAPS_DIR when it is set."""
from __future__ import annotations

import os
from pathlib import Path

from hmpc_env.road.opendrive.samples import packaged_maps


def maps_dir() -> Path | None:
    """$HMPC_MAPS_DIR when it is set and holds .xodr files, else None (tests of extra maps skip)."""
    folder = os.environ.get("HMPC_MAPS_DIR")
    if folder and Path(folder).is_dir() and any(Path(folder).glob("*.xodr")):
        return Path(folder)
    return None


def sample_maps() -> list[Path]:
    """The packaged maps, then those of $HMPC_MAPS_DIR of other names."""
    shipped = packaged_maps()
    d = maps_dir()
    names = {p.name for p in shipped}
    return shipped + (sorted(p for p in d.glob("*.xodr") if p.name not in names) if d else [])


def sample_map(name: str) -> Path | None:
    """The sample map of that file name (:func:`sample_maps`), None when absent."""
    return next((p for p in sample_maps() if p.name == name), None)


def lane(lid: int, width: str = '<width sOffset="0" a="4" b="0" c="0" d="0"/>', kind: str = "driving",
         marks: str = "", extra: str = "", link: str = "") -> str:
    return f'<lane id="{lid}" type="{kind}" level="false"><link>{link}</link>{width}{marks}{extra}</lane>'


def section(s: float = 0.0, left: str = "", right: str = "", centre_marks: str = "") -> str:
    parts = [f'<laneSection s="{s}">']
    if left:
        parts.append(f"<left>{left}</left>")
    parts.append(f'<center><lane id="0" type="none" level="false">{centre_marks}</lane></center>')
    if right:
        parts.append(f"<right>{right}</right>")
    parts.append("</laneSection>")
    return "".join(parts)


def road(rid: str, length: float, geometry: str, sections: str | None = None, link: str = "",
         junction: str = "-1", rule: str | None = None, types: str = "", offset: str = "") -> str:
    if sections is None:
        sections = section(left=lane(1), right=lane(-1))
    rule_attr = f' rule="{rule}"' if rule else ""
    return (f'<road id="{rid}" name="r{rid}" length="{length}" junction="{junction}"{rule_attr}>'
            f"<link>{link}</link>{types}<planView>{geometry}</planView>"
            f"<lanes>{offset}{sections}</lanes></road>")


def geometry(shape: str, length: float, x: float = 0.0, y: float = 0.0, hdg: float = 0.0, s: float = 0.0) -> str:
    return f'<geometry s="{s}" x="{x}" y="{y}" hdg="{hdg}" length="{length}">{shape}</geometry>'


def document(*roads: str, junctions: str = "") -> str:
    body = "\n".join(roads)
    return (f'<?xml version="1.0"?>\n<OpenDRIVE>\n<header revMajor="1" revMinor="6" name="t"/>\n'
            f"{body}\n{junctions}\n</OpenDRIVE>\n")


def write(tmp_path: Path, text: str, name: str = "t.xodr") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def tee_junction(rule: str | None = None, infer_left: bool = False) -> str:
    """Road A (east, 0..100) into junction 9 with connectors S (straight to B), L (left to C),
    R (right to D); every road has lanes 1 and -1 of width 3. With ``infer_left`` the left
    connector has no lane links and no laneLinks, so they must be inferred."""
    w3 = '<width sOffset="0" a="3" b="0" c="0" d="0"/>'

    def two(pred="", succ="", pred1="", succ1=""):
        l1 = lane(1, w3, link=(f'<predecessor id="{pred1}"/>' if pred1 else "") + (f'<successor id="{succ1}"/>' if succ1 else ""))
        r1 = lane(-1, w3, link=(f'<predecessor id="{pred}"/>' if pred else "") + (f'<successor id="{succ}"/>' if succ else ""))
        return section(left=l1, right=r1)

    quarter = 10.0 * 3.141592653589793 / 2.0
    roads = [
        road("A", 100, geometry("<line/>", 100), two(), '<successor elementType="junction" elementId="9"/>', rule=rule),
        road("B", 50, geometry("<line/>", 50, x=120), two(), '<predecessor elementType="junction" elementId="9"/>', rule=rule),
        road("C", 50, geometry("<line/>", 50, x=110, y=10, hdg=3.141592653589793 / 2), two(),
             '<predecessor elementType="junction" elementId="9"/>', rule=rule),
        road("D", 50, geometry("<line/>", 50, x=110, y=-10, hdg=-3.141592653589793 / 2), two(),
             '<predecessor elementType="junction" elementId="9"/>', rule=rule),
    ]
    for cid, shape, length, to in (("S", "<line/>", 20.0, "B"), ("L", '<arc curvature="0.1"/>', quarter, "C"),
                                    ("R", '<arc curvature="-0.1"/>', quarter, "D")):
        links = (f'<predecessor elementType="road" elementId="A" contactPoint="end"/>'
                 f'<successor elementType="road" elementId="{to}" contactPoint="start"/>')
        lanes = two() if (infer_left and cid == "L") else two("-1", "-1", "1", "1")
        roads.append(road(cid, length, geometry(shape, length, x=100), lanes, links, junction="9", rule=rule))
    conns = []
    for k, (cid, to) in enumerate((("S", "B"), ("L", "C"), ("R", "D"))):
        ll = "" if (infer_left and cid == "L") else '<laneLink from="-1" to="-1"/><laneLink from="1" to="1"/>'
        conns.append(f'<connection id="{2 * k}" incomingRoad="A" connectingRoad="{cid}" contactPoint="start">{ll}</connection>')
        ll = "" if (infer_left and cid == "L") else '<laneLink from="1" to="1"/><laneLink from="-1" to="-1"/>'
        conns.append(f'<connection id="{2 * k + 1}" incomingRoad="{to}" connectingRoad="{cid}" contactPoint="end">{ll}</connection>')
    return document(*roads, junctions=f'<junction id="9" name="tee">{"".join(conns)}</junction>')
