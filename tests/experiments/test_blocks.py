from pathlib import Path

import pytest

from pmdc.experiments.blocks import blocks, blocks_of, copy_blocks, mark, unqualified
from pmdc.experiments.report import BLOCKS
from pmdc.experiments.sweep import GRIDS

SOURCE = "\n".join(["# Report", *mark("a", ["new a"]), "between", *mark("b", ["new b", "b2"]), ""])


def test_copy_blocks_replaces_each_named_block_and_nothing_else() -> None:
    target = (
        "top\n<!-- pmdc:b -->\nold b\n<!-- /pmdc:b -->\nmiddle\n<!-- pmdc:a -->\n<!-- /pmdc:a -->\n"
    )
    assert copy_blocks(SOURCE, target, "REPORT.md", "README.md") == (
        "top\n<!-- pmdc:b -->\nnew b\nb2\n<!-- /pmdc:b -->\nmiddle\n"
        "<!-- pmdc:a -->\nnew a\n<!-- /pmdc:a -->\n"
    )


def test_a_block_the_source_lacks_is_refused() -> None:
    with pytest.raises(
        ValueError, match=r"README.md: block\(s\) c are not in REPORT.md, which has: a, b"
    ):
        copy_blocks(SOURCE, "<!-- pmdc:c -->\n<!-- /pmdc:c -->\n", "REPORT.md", "README.md")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x\n<!-- pmdc:a -->\n", "README.md, line 2: block 'a' is never closed"),
        ("<!-- pmdc:a -->\n<!-- pmdc:b -->\n", "line 2: block 'b' opens inside block 'a'"),
        ("<!-- /pmdc:a -->\n", "line 1: block 'a' closes without being open"),
        ("<!-- pmdc:a -->\n<!-- /pmdc:b -->\n", "line 2: block 'b' closes while block 'a' is open"),
        ("x\n<!--pmdc:a-->\n", "line 2: '<!--pmdc:a-->' is not a block marker"),
        (
            "<!-- pmdc:a -->\n<!-- /pmdc:a -->\n<!-- pmdc:a -->\n",
            "line 3: block 'a' appears twice",
        ),
    ],
)
def test_malformed_blocks_are_refused_with_their_line(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        blocks(text, "README.md")


def test_line_ends_and_the_last_newline_are_kept() -> None:
    target = "top\r\n<!-- pmdc:a -->\r\nold\r\n<!-- /pmdc:a -->\r\nend"
    updated = copy_blocks(SOURCE, target, "REPORT.md", "README.md")
    assert updated == "top\r\n<!-- pmdc:a -->\r\nnew a\r\n<!-- /pmdc:a -->\r\nend"


def test_markers_in_fenced_code_or_inside_a_line_are_text() -> None:
    text = "```\n<!-- pmdc:a -->\n```\nwrite `<!-- pmdc:b -->` to mark b\n"
    assert blocks(text, "README.md") == {}


def test_a_block_naming_a_sweep_takes_that_sweeps_report_only() -> None:
    target = (
        "<!-- pmdc:paper/a -->\npaper's a\n<!-- /pmdc:paper/a -->\n"
        "<!-- pmdc:teleop/a -->\nold\n<!-- /pmdc:teleop/a -->\n"
        "<!-- pmdc:b -->\n<!-- /pmdc:b -->\n"
    )
    assert copy_blocks(SOURCE, target, "REPORT.md", "README.md", sweep="teleop") == (
        "<!-- pmdc:paper/a -->\npaper's a\n<!-- /pmdc:paper/a -->\n"
        "<!-- pmdc:teleop/a -->\nnew a\n<!-- /pmdc:teleop/a -->\n"
        "<!-- pmdc:b -->\nnew b\nb2\n<!-- /pmdc:b -->\n"
    )
    assert list(blocks(target, "README.md")) == ["paper/a", "teleop/a", "b"]
    assert blocks_of(list(blocks(target, "README.md")), "paper") == ["paper/a", "b"]
    assert unqualified("teleop_forecast_frame/a") == "a"


def test_a_sweeps_block_the_report_lacks_is_refused_and_another_sweeps_is_not_read() -> None:
    target = "<!-- pmdc:teleop/c -->\n<!-- /pmdc:teleop/c -->\n"
    with pytest.raises(ValueError, match=r"block\(s\) teleop/c are not in REPORT.md"):
        copy_blocks(SOURCE, target, "REPORT.md", "README.md", sweep="teleop")
    assert copy_blocks(SOURCE, target, "REPORT.md", "README.md", sweep="paper") == target


def test_the_readmes_blocks_are_the_reports_and_each_names_a_grid_we_have() -> None:
    readme = Path(__file__).parents[2] / "README.md"
    names = list(blocks(readme.read_text(encoding="utf-8"), "README.md"))
    assert {name.partition("/")[0] for name in names} == {"paper", "teleop"}
    assert {unqualified(name) for name in names} <= set(BLOCKS)
    assert {"paper", "teleop"} <= {grid.name for grid in GRIDS.values()}
