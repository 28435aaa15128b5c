"""Remove the docstrings from a generated type stub (as typeshed's stubs have none: the
module's docstrings are its own), rewriting the file in place."""

from __future__ import annotations

import ast
import sys
from pathlib import Path


class _Strip(ast.NodeTransformer):
    def generic_visit(self, node: ast.AST) -> ast.AST:
        super().generic_visit(node)
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and _is_docstring(body[0]):
            node.body = body[1:] or [ast.Expr(ast.Constant(...))]  # type: ignore[attr-defined]
        return node


def _is_docstring(statement: ast.stmt) -> bool:
    return (
        isinstance(statement, ast.Expr)
        and isinstance(statement.value, ast.Constant)
        and isinstance(statement.value.value, str)
    )


def main() -> None:
    path = Path(sys.argv[1])
    tree = _Strip().visit(ast.parse(path.read_text(encoding="utf-8")))
    path.write_text(ast.unparse(tree) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
