"""No test asserts that a computed float equals a literal without saying why that is exact.

A computed float compared with ``==`` to a literal (``x == 0.0``, ``y == 1.5``, ``v == [0.0] * 3``,
``np.testing.assert_array_equal(a, [1.0, 0, 0])``), or two computed results held to
``assert_close(…, rtol=0, atol=0)``, holds on one CPU and may fail on another: a
sum in another order, a fused multiply-add, another SIMD width give other last bits (issue 45:
``true_translation_mm == 0.0`` got 2.78e-14 on an AMD EPYC). Such a comparison needs a tolerance
derived from what is tested — or, where the value is exact by construction (a setting read back,
a count over a count, 0 · x, a value the code clamps or copies, a binary fraction), a comment
``# exact: <why>`` on the statement's lines. This test reads every test file's syntax tree and
lists each such assertion that has neither.
"""
from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

TESTS = Path(__file__).resolve().parent
MARK = "# exact:"
#: numpy's exact-equality assertions (a float literal among their arguments is judged as ``==``)
EXACT_CALLS = {"assert_array_equal", "assert_equal"}
#: closeness assertions, exact when given ``rtol=0, atol=0`` (torch's, numpy's)
CLOSE_CALLS = {"assert_close", "assert_allclose"}


def _float_literal(node: ast.AST) -> bool:
    """A float literal, or a list / tuple / ``[...] * n`` / unary ± holding one."""
    if isinstance(node, ast.Constant):
        return isinstance(node.value, float)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        return _float_literal(node.operand)
    if isinstance(node, (ast.List, ast.Tuple)):
        return any(_float_literal(e) for e in node.elts)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult):
        return _float_literal(node.left) or _float_literal(node.right)
    return False


def _zero_tolerances(call: ast.Call) -> bool:
    """``rtol=0`` and ``atol=0`` both given (as literals): a closeness check that asks for equality."""
    tol = {k.arg: k.value for k in call.keywords if k.arg in ("rtol", "atol")}
    return len(tol) == 2 and all(isinstance(v, ast.Constant) and v.value == 0 for v in tol.values())


def _exact_comparisons(tree: ast.AST):
    """(first line, last line) of every assertion statement that compares floats exactly: ``assert``
    with ``==`` / ``!=`` against a float literal, numpy's exact-equality calls given one, or
    ``assert_close`` / ``assert_allclose`` with ``rtol=0, atol=0``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Assert):
            for c in ast.walk(node.test):
                if isinstance(c, ast.Compare):
                    sides = [c.left, *c.comparators]
                    if any(isinstance(op, (ast.Eq, ast.NotEq)) and (_float_literal(a) or _float_literal(b))
                           for op, a, b in zip(c.ops, sides, sides[1:])):
                        yield node.lineno, node.end_lineno
                        break
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
            f = node.value.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if (name in EXACT_CALLS and any(_float_literal(a) for a in node.value.args)
                    or name in CLOSE_CALLS and _zero_tolerances(node.value)):
                yield node.lineno, node.end_lineno


def _comment_lines(source: str) -> dict[int, str]:
    return {tok.start[0]: tok.string for tok in tokenize.generate_tokens(io.StringIO(source).readline)
            if tok.type == tokenize.COMMENT}


def unexplained_exact_comparisons(path: Path) -> list[str]:
    """``file:line: text`` of each exact float comparison in ``path`` with no ``# exact:`` comment
    on its lines (or on the line just above it)."""
    source = path.read_text()
    comments = _comment_lines(source)
    lines = source.splitlines()
    out = []
    for first, last in sorted(set(_exact_comparisons(ast.parse(source)))):
        if not any(MARK in comments.get(k, "") for k in range(first - 1, last + 1)):
            out.append(f"{path.name}:{first}: {lines[first - 1].strip()}")
    return out


def test_no_test_compares_a_computed_float_exactly_without_saying_why():
    bad = [b for f in sorted(TESTS.rglob("*.py")) for b in unexplained_exact_comparisons(f)]
    assert not bad, ("exact comparisons with a float literal: give each a tolerance derived from what it "
                     f"tests, or a '{MARK} <why>' comment where the value is exact by construction:\n"
                     + "\n".join(bad))


def test_the_check_finds_what_it_is_meant_to(tmp_path):
    """The scanner itself: each form of exact comparison is found; a tolerance, an integer, a
    comparison outside an assertion and a commented one are not."""
    f = tmp_path / "sample.py"
    f.write_text("\n".join([
        "def test_a(x, y, v, a):",
        "    assert x == 0.0",                           # 2: found
        "    assert 0.5 != y and x > 1",                 # 3: found (either side, !=)
        "    assert v == [0.0] * 3",                     # 4: found
        "    assert v == (1, -2.5)",                     # 5: found
        "    np.testing.assert_array_equal(a, [1.0, 0, 0])",  # 6: found
        "    assert (x ==",                              # 7: found, over two lines
        "            1e-3)",
        "    assert x == pytest.approx(0.1, abs=1e-9)",  # a tolerance
        "    assert x == 3 and v == [1, 2]",             # integers
        "    ok = x == 0.0",                             # not an assertion
        "    assert x == 2.0  # exact: a setting read back",
        "    # exact: 0 times a finite number",
        "    assert y == 0.0",
        "    assert np.allclose(a, 0.0) and x <= 1.0",   # not equality
        "    torch.testing.assert_close(a, v, rtol=0, atol=0)",  # 16: found, tolerances of zero
        "    np.testing.assert_allclose(a, v, rtol=0, atol=1e-12)",  # a tolerance
    ]) + "\n")
    found = [int(s.split(":")[1]) for s in unexplained_exact_comparisons(f)]
    assert found == [2, 3, 4, 5, 6, 7, 16]
