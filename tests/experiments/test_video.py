"""The video path check names the option it came from."""

import pytest

from pmdc.experiments.video import check_video_path


@pytest.mark.parametrize("argument", ["--video", "--out"])
def test_check_video_path_names_its_argument(tmp_path, argument):
    assert check_video_path(tmp_path / "clip.gif", argument) == tmp_path / "clip.gif"
    with pytest.raises(ValueError, match=f"^{argument} must end in one of"):
        check_video_path(tmp_path / "clip.avi", argument)
    with pytest.raises(ValueError, match=f"^{argument} .*: the folder .* does not exist"):
        check_video_path(tmp_path / "missing" / "clip.mp4", argument)
