"""C sources kept as template files in the package (``templates/*.c.in``, ``*.h.in``).

Templates are `string.Template` text: ``${NAME}`` placeholders are filled with sizes and
names read from the model, never typed into the template.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from string import Template


@cache
def template(package: str, file: str) -> Template:
    """Return the template file ``file`` of ``package``'s ``templates`` folder."""
    return Template(resources.files(package).joinpath("templates", file).read_text(encoding="utf-8"))


def render(package: str, file: str, /, **values: object) -> str:
    """Return the template ``file`` of ``package`` with every placeholder filled (a missing one raises KeyError)."""
    return template(package, file).substitute({k: str(v) for k, v in values.items()})
