"""The type stubs (trocar.pyi) declare everything the module has, and
everything has a docstring."""
import ast
import pathlib

import trocar

STUBS = pathlib.Path(__file__).resolve().parents[1] / "trocar.pyi"


def declared():
    tree = ast.parse(STUBS.read_text())
    names, members = set(), {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        if isinstance(node, ast.AnnAssign):
            names.add(node.target.id)
        if isinstance(node, ast.ClassDef):
            members[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
    return names, members


def public(obj):
    return {n for n in dir(obj) if not n.startswith("_")}


def test_every_name_of_the_module_is_in_the_stubs():
    names, members = declared()
    missing = public(trocar) - names - {"trocar"}  # the extension module itself
    assert not missing, f"not in trocar.pyi: {sorted(missing)}"
    for cls in ["DQ", "Robot"]:
        gone = public(getattr(trocar, cls)) - members[cls]
        assert not gone, f"{cls} members not in trocar.pyi: {sorted(gone)}"


def test_everything_has_a_docstring():
    undocumented = [
        n for n in public(trocar) - {"trocar", "i_", "j_", "k_", "E_"}
        if not (getattr(trocar, n).__doc__ or "").strip()
    ]
    for cls in ["DQ", "Robot"]:
        c = getattr(trocar, cls)
        undocumented += [f"{cls}.{n}" for n in public(c) if not (getattr(c, n).__doc__ or "").strip()]
    assert not undocumented, undocumented
