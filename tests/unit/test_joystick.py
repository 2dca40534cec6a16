"""Joystick profiles: interpolation, and rejection of bad files with file and line."""
import pytest

from wallmo.operation.joystick import ALPHA_RATE_MAX, Profile, ProfileError


def write(tmp_path, text, name="p.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_alpha_and_knob_interpolate_and_mode_is_piecewise_constant():
    prof = Profile.from_rows([(0.0, 3, 0.0, 1.0), (0.2, 3, 1.0, 0.5), (0.4, 3, 0.0, 0.5),
                              (0.5, 1, 0.0, 0.5)])
    assert prof.sample(0.1) == pytest.approx((3, 0.5, 0.75), abs=1e-15)
    assert prof.sample(0.3) == pytest.approx((3, 0.5, 0.5), abs=1e-15)
    assert prof.sample(0.5)[0] == 1 and prof.sample(0.45)[0] == 3
    assert prof.sample(-1.0) == (3, 0.0, 1.0) and prof.sample(9.0) == (1, 0.0, 0.5)


def test_csv_round_trip(tmp_path):
    prof = Profile.from_rows([(0.0, 2, 0.0, 1.0), (0.1, 2, -0.3333333333333333, 1.0)])
    path = tmp_path / "x.csv"
    prof.to_csv(path)
    assert Profile.from_csv(path).sample(0.05) == prof.sample(0.05)


@pytest.mark.parametrize("text, line, message", [
    ("time,mode,alpha\n0,3,0\n", 1, "missing column.*knob"),
    ("time,mode,alpha,knob\n0,3,0,1\n0,3,0.1,1\n", 3, "does not increase"),
    ("time,mode,alpha,knob\n0,3,0,1\n0.001,3,1,1\n", 3, "rate of 1000"),
    ("time,mode,alpha,knob\n0,3,0,1\n1,3,0.5,1\n2,1,0.5,1\n", 4, "mode changes from 3 to 1 while alpha"),
    ("time,mode,alpha,knob\n0,3,0,1\n1,7,0,1\n", 3, "mode = 7"),
    ("time,mode,alpha,knob\n0,3,1.5,1\n", 2, r"alpha = 1.5 is outside \[-1, 1\]"),
    ("time,mode,alpha,knob\n0,3,0,2\n", 2, r"knob = 2.0 is outside \[0, 1\]"),
    ("time,mode,alpha,knob\n0,3,x,1\n", 2, "not a number"),
    ("time,mode,alpha,knob\n0,3,nan,1\n", 2, "not a finite number"),
    ("", 1, "empty file"),
])
def test_bad_profiles_name_file_and_line(tmp_path, text, line, message):
    path = write(tmp_path, text)
    with pytest.raises(ProfileError, match=message) as err:
        Profile.from_csv(path)
    assert str(err.value).startswith(f"{path}:{line}:")


def test_missing_file(tmp_path):
    with pytest.raises(ProfileError, match="cannot read joystick profile"):
        Profile.from_csv(tmp_path / "nope.csv")


def test_rate_limit_allows_full_deflection_at_the_limit():
    Profile.from_rows([(0.0, 3, 0.0, 1.0), (1.0 / ALPHA_RATE_MAX, 3, 1.0, 1.0)])


@pytest.mark.parametrize("text, line, message", [
    # time going back, not only standing still
    ("time,mode,alpha,knob\n0,3,0,1\n1,3,0,1\n0.5,3,0,1\n", 4, r"time = 0.5 s does not increase \(previous row has 1.0 s\)"),
    ("time,mode,alpha,knob\n-1,3,0,1\n", 2, "time = -1.0 s is negative"),
    # the jump is checked between rows, in either direction, and names both values
    ("time,mode,alpha,knob\n0,3,1,1\n0.01,3,0,1\n", 3, r"alpha jumps from 1.0 to 0.0 in 0.01 s, a rate of 100 1/s > 50.0 1/s"),
    # the time between the rows without float noise (0.31 - 0.3 = 0.010000000000000009)
    ("time,mode,alpha,knob\n0,3,0,1\n0.3,3,0,1\n0.31,3,1,1\n", 4, r"alpha jumps from 0.0 to 1.0 in 0.01 s, a rate"),
    # a mode change needs alpha = 0 on the row before as well as on its own row
    ("time,mode,alpha,knob\n0,3,0,1\n0.1,3,0.5,1\n0.2,1,0,1\n", 4, r"mode changes from 3 to 1 while alpha != 0 \(alpha = 0.5 -> 0.0\)"),
    ("time,mode,alpha,knob\n0,3,0,1\n0.1,2,0.5,1\n", 3, "mode changes from 3 to 2 while alpha != 0"),
    ("time,mode,alpha,knob\n0,3,0,1\n0.5,3,0\n", 3, "expected 4 columns, got 3"),
    ("time,mode,alpha,knob\n0,1.5,0,1\n", 2, "mode = '1.5' is not one of"),
    ("alpha,knob\n0,1\n", 1, r"missing column\(s\) time, mode"),
])
def test_more_bad_profiles_name_file_and_line(tmp_path, text, line, message):
    path = write(tmp_path, text)
    with pytest.raises(ProfileError, match=message) as err:
        Profile.from_csv(path)
    assert str(err.value).startswith(f"{path}:{line}:")


def test_line_numbers_count_blank_lines_and_columns_may_come_in_any_order(tmp_path):
    path = write(tmp_path, "knob,alpha,time,mode,comment\n1,0,0,3,start\n\n1,0.5,1,3,x\n\n1,0.5,2,1,bad\n")
    with pytest.raises(ProfileError, match="mode changes from 3 to 1") as err:
        Profile.from_csv(path)
    assert str(err.value).startswith(f"{path}:6:")
    good = write(tmp_path, "knob,alpha,time,mode\r\n1,0,0,3\r\n\r\n0.5,0.5,1,3\r\n", "ok.csv")
    assert Profile.from_csv(good).sample(0.5) == pytest.approx((3, 0.25, 0.75))


def test_a_spreadsheet_byte_order_mark_is_not_part_of_the_first_column(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes("\ufefftime,mode,alpha,knob\n0,3,0,1\n1,3,1,1\n".encode("utf-8"))
    assert Profile.from_csv(path).sample(1.0) == (3, 1.0, 1.0)


def test_missing_file_names_the_file_and_the_reason(tmp_path):
    path = tmp_path / "nope.csv"
    with pytest.raises(ProfileError) as err:
        Profile.from_csv(path)
    assert str(err.value) == f"{path}: cannot read joystick profile: No such file or directory"
    with pytest.raises(ProfileError, match="cannot read joystick profile: Is a directory"):
        Profile.from_csv(tmp_path)


def test_rows_given_in_code_are_checked_with_their_row_number():
    with pytest.raises(ProfileError, match=r"^<stick>:2: alpha jumps from 0.0 to 1.0"):
        Profile.from_rows([(0.0, 3, 0.0, 1.0), (0.001, 3, 1.0, 1.0)], source="<stick>")
    with pytest.raises(ProfileError, match="the profile has no rows"):
        Profile.from_rows([], source="<stick>")
