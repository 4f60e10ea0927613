"""
Move multi-line docstring summaries to the second line, as ament_pep257 (D213) wants.

ament_pep257 ignores D212 and so enforces D213: a multi-line docstring starts with a bare
triple quote and its summary on the next line. Usage: python tools/fix_docstrings.py PATH...
"""

import ast
import pathlib
import sys


def fix_source(text: str) -> str:
    """Return ``text`` with every multi-line docstring's summary moved to its second line."""
    tree = ast.parse(text)
    lines = text.splitlines(keepends=True)
    starts = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                expr = body[0].value
                if expr.end_lineno > expr.lineno:
                    starts.append((expr.lineno - 1, expr.col_offset))
    for row, col in sorted(starts, reverse=True):
        line = lines[row]
        quote = line[col:col + 3]
        if quote not in ('"""', "'''") or line[col + 3:].strip() == '':
            continue
        indent = ' ' * col
        lines[row] = line[:col + 3] + '\n' + indent + line[col + 3:]
    return ''.join(lines)


def main(paths: list[str]) -> int:
    """Fix every .py file under the given paths in place."""
    for root in paths:
        root_path = pathlib.Path(root)
        files = [root_path] if root_path.is_file() else sorted(root_path.rglob('*.py'))
        for path in files:
            text = path.read_text()
            new = fix_source(text)
            if new != text:
                path.write_text(new)
                print(f'fixed {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
