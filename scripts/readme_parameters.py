"""Print the planner_node parameter table of the README from the declared parameters.

Usage: .venv/bin/python scripts/readme_parameters.py > /tmp/params.md
"""

from manip_planner.msg_adapters.params import PARAMETERS


def _default(value) -> str:
    if isinstance(value, str):
        return f"`{value!r}`" if value == "" else f"`{value}`"
    if isinstance(value, (list, tuple)):
        return f"`{list(value)}`"
    if isinstance(value, float):
        return f"`{value:g}`"
    return f"`{value}`"


def main() -> None:
    print("| parameter | default | description |")
    print("|---|---|---|")
    for spec in PARAMETERS:
        text = spec.description.replace("|", "\\|")
        if spec.range is not None:
            text += f" Range {spec.range[0]:g} to {spec.range[1]:g}."
        if spec.choices is not None:
            text += " One of " + ", ".join(spec.choices) + "."
        if spec.read_only:
            text += " Read-only."
        print(f"| `{spec.name}` | {_default(spec.default)} | {text} |")


if __name__ == "__main__":
    main()
