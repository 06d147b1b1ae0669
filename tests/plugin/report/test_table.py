"""The terminal table: control characters escaped, large cases in the plain layout."""

from __future__ import annotations

from lensprint.plugin.report import render


def _row(index: int, **overrides):
    row = {"path": f"/evidence/IMG_{index:05d}.JPG", "sha256": f"{index:064x}",
           "exif_make": "Canon", "exif_model": "Canon PowerShot A80",
           "predicted_camera": "Canon PowerShot A80", "probability": 0.97, "zoom_interval": 1,
           "k1": 0.048, "k2": -0.01, "flags": [], "error": None}
    row.update(overrides)
    return row


def test_control_characters_cannot_forge_rows_or_colour_the_terminal():
    hostile = _row(1, path="/evidence/a\nFAKE ROW.jpg", exif_model="\x1b[2J\x1b[31mEvil")
    for table in (render.to_table([hostile], "t"),
                  render._plain_table([hostile], "t", ["header\x1b[0m"])):
        assert "\x1b" not in table and "FAKE ROW" in table
        assert "a\\x0aFAKE ROW" in table
        assert "\\x1b[2J" in table


def test_large_case_uses_plain_layout_with_every_file_flagged_first():
    rows = [_row(i) for i in range(render.PLAIN_TABLE_ROWS + 5)]
    rows[-1] = _row(99999, flags=["exif_model_mismatch"])
    table = render.to_table(rows, "case big", ["database: sqlite:///x.db"])
    lines = table.splitlines()
    assert lines[0] == "database: sqlite:///x.db" and lines[1] == "case big"
    body = lines[3:]
    assert len(body) == len(rows)
    assert "exif_model_mismatch" in body[0]  # flagged files first
    assert "┃" not in table  # not rich's box drawing
    assert all(f"{i:064x}"[:12] in table for i in range(render.PLAIN_TABLE_ROWS))


def test_model_already_naming_its_maker_is_not_repeated():
    table = render.to_table([_row(1)], "t")
    assert "Canon Canon" not in table and "Canon PowerShot A80" in table


def _deep(index: int, **overrides):
    folder = "/mnt/case-2026-114/exhibit-07/sd-card.E01!/p1/DCIM/100CANON"
    return _row(index, path=f"{folder}/IMG_{index:04d}.JPG", **overrides)


def test_short_path_keeps_the_name_and_its_folder():
    assert render.short_path("/a/b/DCIM/100CANON/IMG_0001.JPG") == "…/100CANON/IMG_0001.JPG"
    assert render.short_path("IMG_0001.JPG") == "IMG_0001.JPG"
    assert render.short_path("seized/IMG_0001.JPG") == "seized/IMG_0001.JPG"
    long_name = "x" * 50 + "_0001.jpg"
    assert render.short_path(f"/a/{long_name}", 20) == "…" + long_name[-19:]


def test_each_file_is_one_line_at_80_and_120_columns_and_no_flag_is_hidden():
    rows = [_deep(i) for i in range(5)]
    rows[2] = _deep(2, flags=["exif_model_mismatch"])
    for width in (80, 120):
        table = render.to_table(rows, "camera-match report — case c", width=width)
        lines = table.splitlines()
        assert max(map(len, lines)) <= width
        for i in range(5):
            [line] = [x for x in lines if f"IMG_{i:04d}.JPG" in x]  # one line, name whole
            assert "100CANON" in line
        assert "exif_model_mismatch" in next(x for x in lines if "IMG_0002.JPG" in x)
    narrow = render.to_table(rows, "t", width=80)
    assert "sha256" in narrow.split("\n", 1)[0] and "left out" in narrow.split("\n", 1)[0]
    wide = render.to_table(rows, "t", width=200)
    assert "left out" not in wide and f"{3:064x}"[:12] in wide and "0.0480" in wide


def test_many_flags_wrap_instead_of_being_cut():
    flags = ["exif_model_mismatch", "quantization_mismatch", "header_mismatch",
             "lensfun_inconsistent", "datetime_inconsistent"]
    table = render.to_table([_deep(1, flags=flags)], "t", width=80)
    assert all(flag in table for flag in flags)
    assert max(map(len, table.splitlines())) <= 80


def test_provenance_lines_are_never_wrapped():
    url = "database: sqlite:////" + "/".join(["very-long-folder-name"] * 8) + "/lensprint.db"
    table = render.to_table([_row(1)], "t", [url], width=80)
    assert table.splitlines()[0] == url


def test_unit_column_fits_at_80_columns():
    rows = [_deep(i, unit_status="not_comparable") for i in range(3)]
    rows[1] = _deep(1, unit_status="compared", predicted_unit="SN-00417", unit_pce=812.0,
                    flags=["exif_model_mismatch"])
    table = render.to_table(rows, "t", width=80)
    assert max(map(len, table.splitlines())) <= 80
    assert "unit (PCE)"[:8] in table and "SN-00417" in table
    wide = render.to_table(rows, "t", width=200)
    assert "SN-00417 (812)" in wide and "no comparable size" in wide


def test_no_probability_beside_no_camera():
    rejected = _row(2, predicted_camera=None, probability=0.9961, flags=["unknown_camera"])
    for table in (render.to_table([_row(1), rejected], "t"),
                  render._plain_table([_row(1), rejected], "t", [])):
        line = next(x for x in table.splitlines() if "IMG_00002" in x)
        assert "1.00" not in line and "0.99" not in line and "unknown_camera" in line
        assert "0.97" in next(x for x in table.splitlines() if "IMG_00001" in x)
