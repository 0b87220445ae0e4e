"""``granhydro keys``: every scene key with its unit, default, valid range and meaning, from the definitions the
scene loader enforces (granhydro/scene.py), so the table cannot drift from the code."""
from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("keys", help="list the scene keys: unit, default, valid range, meaning",
                       description="Every key of a scene file (TOML) with its unit, default, valid range and meaning, "
                                   "read from the definitions the loader enforces. Code units m = sigma = k_B = 1.")
    p.add_argument("sections", nargs="*", help="sections to list (default: all): material domain initial numerics "
                   "stop output dsmc drive walls model kinetic")
    p.add_argument("--markdown", action="store_true", help="a Markdown table instead of aligned text")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ..cliutil import UsageError
    from ..scene import key_table, scene_sections

    known = list(scene_sections())
    bad = [s for s in args.sections if s not in known]
    if bad:
        raise UsageError(f"section {bad[0]!r} is not a scene section; valid: {', '.join(known)}")
    rows = key_table(args.sections or None)
    cols = ("key", "unit", "default", "valid", "doc")
    if args.markdown:
        print("| " + " | ".join(cols) + " |")
        print("|" + "---|" * len(cols))
        for r in rows:
            print("| " + " | ".join(str(r[c]).replace("|", "\\|") for c in cols) + " |")
        return 0
    width = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in cols[:-1]}
    print("  ".join(c.ljust(width[c]) for c in cols[:-1]) + "  doc")
    for r in rows:
        print("  ".join(str(r[c]).ljust(width[c]) for c in cols[:-1]) + "  " + r["doc"])
    return 0
