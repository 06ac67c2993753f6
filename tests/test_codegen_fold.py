"""The folding passes of `strelc compile` on hand-written functions: what each removes, and what it must keep."""

from __future__ import annotations

import ast
import textwrap

from strelc.codegen import fold, shake


def fn(src: str) -> ast.FunctionDef:
    node = ast.parse(textwrap.dedent(src)).body[0]
    assert isinstance(node, ast.FunctionDef)
    return node


def folded(src: str, **kw: object) -> str:
    f = fn(src)
    return ast.unparse(fold.fold_functions({f.name: f}, {}, **kw).get(f.name, f))  # type: ignore[arg-type]


def test_a_local_bound_once_to_a_constant_is_read_as_it() -> None:
    out = folded("""
        def team(B, values):
            beta = None
            if beta is None:
                return B.min(values)
            return B.smooth(values, beta)""")
    assert out == "def team(B, values):\n    return B.min(values)"


def test_a_local_bound_twice_is_kept() -> None:
    out = folded("""
        def f(x):
            beta = None
            beta = x
            return beta""")
    assert "beta = None" in out and "return beta" in out


def test_an_absorbing_constant_ends_an_and_of_flags() -> None:
    assert "linearized" not in folded("""
        def f(B, want_lengths):
            if want_lengths and False:
                return B.linearized()
            return B.plain()""")
    kept = folded("""
        def f(x):
            return g(x) and False""")  # g(x) may have an effect: it still runs
    assert "g(x) and False" in kept


def test_a_parameter_with_a_few_constants_folds_the_tests_they_decide() -> None:
    src = """
        def dense(variant):
            if variant == 'const':
                return 1
            if variant == 'static':
                return 2
            return sorted_sweep()"""
    out = folded(src, choices={"dense": {"variant": frozenset({"const", "static"})}})
    assert "sorted_sweep" not in out and "return 2" in out
    out = folded(src, choices={"dense": {"variant": frozenset({"const", "sorted"})}})
    assert "sorted_sweep" in out and "return 2" not in out


def test_the_choices_pass_through_a_closure_to_the_function_it_calls() -> None:
    factory = fn("""
        def _dense(variant):
            def run(B):
                return dense(B, variant)
            return run""")
    dense = fn("def dense(B, variant):\n    return variant")
    table = ast.parse("T = (Form('a', always, _dense('const')), Form('b', always, _dense('static')))")
    found = fold.argument_choices({"_dense": factory, "dense": dense}, [factory, table],
                                  {"_dense": {"variant": frozenset({"const", "static"})}})
    assert found == {"_dense": {"variant": frozenset({"const", "static"})},
                     "dense": {"variant": frozenset({"const", "static"})}}


def test_a_form_run_takes_the_constants_of_the_run_calls_that_fit_it() -> None:
    windows = fn("def _windows(B, x, past, beta):\n    return x")
    temporal = fn("def temporal(B, x, form):\n    return form.run(B, x, False, None)")
    reach = fn("def reach(B, a, form):\n    return form.run(B, a)")  # another table's run: does not fit
    table = ast.parse("T = (Form('windows', always, _windows),)")
    found = fold.argument_choices({"_windows": windows}, [temporal, reach, table], runs={"_windows"})
    assert found == {"_windows": {"past": frozenset({False}), "beta": frozenset({None})}}


def test_parameters_no_body_reads_are_dropped_with_their_arguments() -> None:
    finish = fn("def _finish(B, parts, empty, scale, sigma):\n    return B.where(parts, empty)")
    reach = fn("def reach(B, p, e):\n    return _finish(B, p, e, bound.scale(), sigma_dist_le)")
    dead = fold.dead_parameters({"_finish": finish, "reach": reach}, [finish, reach])
    assert dead == {"_finish": {"scale", "sigma"}}
    signatures = {"_finish": finish, "reach": reach}
    assert ast.unparse(fold.drop_parameters(finish, dead, signatures)).startswith("def _finish(B, parts, empty):")
    assert "_finish(B, p, e)" in ast.unparse(fold.drop_parameters(reach, dead, signatures))
    tail = ast.parse("v = _finish(B, 1, 2, 3, 4)")  # called from the generated code: its signature stays
    assert "_finish" not in fold.dead_parameters({"_finish": finish}, [finish, tail])


def test_docstrings_keep_their_first_sentence_or_clause() -> None:
    src = '''def f():
    """The first sentence. The second one
    goes on.

    A paragraph."""
    return 1


def g():
    """(R+, R-) of the route count: admissible targets l' != l by the sign of their best value, summed over the
    axis; counts carry no gradient, and this clause is long enough to need a cut."""
    return 2'''
    out = shake.short_docstrings(src)
    assert '    """The first sentence."""\n    return 1' in out
    assert '    """(R+, R-) of the route count."""\n    return 2' in out  # no ";" clause fits: the one before ":"
    assert out.count('"""') == 4 and "A paragraph" not in out
