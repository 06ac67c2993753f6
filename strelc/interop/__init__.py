"""Interoperation with other STREL tools: MoonLight scripts (.mls) in and out.

``import_mls(text, name)`` gives a strelc :class:`strelc.syntax.ast.Program` and
``export_mls(checked_program)`` MoonLight script text; docs/moonlight.md says what maps to
what and where MoonLight's values differ from the published semantics.
"""

from strelc.interop.mls_export import export_mls
from strelc.interop.mls_import import import_mls

__all__ = ["export_mls", "import_mls"]
