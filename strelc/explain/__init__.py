"""Why a spec has its value at (t, agent): the deciding sub-formula, step, agent and route, recursively.

``explain(spec, trace, t, agent)`` returns a :class:`Report` whose ``tree`` is an
:class:`Explanation` per deciding sub-formula; ``render(report)`` is the short text
``strelc monitor --explain`` prints.  Values are the exact robust semantics (beta unset).
"""

from strelc.explain.tree import Explanation, Report, render, report_json
from strelc.explain.witness import explain

__all__ = ["Explanation", "Report", "explain", "render", "report_json"]
