"""ORB-SLAM3 settings: written with the right types, checked, overridden, loaded for real."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import pytest
from orbslam_child import needs_orbslam3, run_orbslam3, thermal_frames

from thermbench.errors import InputError
from thermbench.geometry import Intrinsics
from thermbench.slam.settings import (
    KINDS,
    apply_overrides,
    auto_new_size,
    default_levels,
    dump_settings,
    load_settings,
    orbslam3_settings,
    parse_settings,
    validate_settings,
)
from thermbench.slam.vocabulary import build_vocabulary, orb_descriptors, write_vocabulary

BOSON = Intrinsics(640, 512, 686.2, 686.9, 319.1, 255.4)
TINY = Intrinsics(160, 128, 171.5, 171.7, 79.6, 63.8)


def test_generated_settings_parse_back_with_the_right_types() -> None:
    text = orbslam3_settings(BOSON, fps=29.97, depth_factor=5000.0)
    assert text.startswith('%YAML:1.0\n')
    assert 'Camera1.fx: 686.2\n' in text
    settings = parse_settings(text)
    assert settings['File.version'] == '1.0'
    assert settings['Camera.type'] == 'PinHole'
    for key, value in settings.items():
        kind = KINDS[key]
        expected = {'real': float, 'int': int, 'string': str}[kind]
        assert type(value) is expected, key
    assert settings['Camera1.fx'] == pytest.approx(686.2)
    assert (settings['Camera.width'], settings['Camera.height']) == (640, 512)
    assert settings['Camera.fps'] == 30
    assert settings['RGBD.DepthMapFactor'] == 5000.0
    assert settings['ORBextractor.nLevels'] == 8
    validate_settings(settings, image_size=(640, 512))


def test_whole_numbers_are_still_written_as_reals() -> None:
    cam = Intrinsics(640, 480, 450.0, 450.0, 320.0, 240.0)
    text = orbslam3_settings(cam, fps=30, baseline_m=1e-5)
    assert 'Camera1.fx: 450.0\n' in text
    assert 'Camera1.cx: 320.0\n' in text
    assert 'Stereo.b: 1.0e-05\n' in text
    assert type(parse_settings(text)['Stereo.b']) is float


def test_small_images_get_fewer_pyramid_levels() -> None:
    assert default_levels(160, 128) == 3
    assert default_levels(320, 256) == 7
    assert default_levels(640, 512) == 8
    assert default_levels(64, 48) == 1
    as_is = parse_settings(orbslam3_settings(TINY, fps=9, new_size=None))
    assert as_is['ORBextractor.nLevels'] == 3
    assert 'Camera.newWidth' not in as_is
    assert parse_settings(orbslam3_settings(TINY, fps=9, n_levels=5))['ORBextractor.nLevels'] == 5


def test_small_images_are_upscaled_inside_orbslam3_by_default() -> None:
    assert auto_new_size(160, 128) == (320, 256)
    assert auto_new_size(128, 96) == (384, 288)
    assert auto_new_size(320, 256) is None
    settings = parse_settings(orbslam3_settings(TINY, fps=9))
    assert (settings['Camera.width'], settings['Camera.height']) == (160, 128)  # the images
    assert (settings['Camera.newWidth'], settings['Camera.newHeight']) == (320, 256)
    assert settings['ORBextractor.nLevels'] == 7  # counted at 320x256
    # ORB-SLAM3 multiplies cx by 2; cv::resize puts the old pixel centre x at 2x + 0.5.
    assert 2 * settings['Camera1.cx'] == pytest.approx((TINY.cx + 0.5) * 2 - 0.5)
    assert 2 * settings['Camera1.cy'] == pytest.approx((TINY.cy + 0.5) * 2 - 0.5)
    assert settings['Camera1.fx'] == TINY.fx
    assert 'Camera.newWidth' not in parse_settings(orbslam3_settings(BOSON, fps=30))


def test_distortion_is_written_in_the_cameras_model() -> None:
    cam = Intrinsics(640, 512, 686.2, 686.9, 319.1, 255.4, distortion=(-0.1, 0.02, 0.0, 0.0, 0.0))
    settings = parse_settings(orbslam3_settings(cam, fps=30))
    assert settings['Camera1.k1'] == pytest.approx(-0.1)
    assert settings['Camera1.k3'] == 0.0
    fish = Intrinsics(640, 512, 400.0, 400.0, 320.0, 256.0, 'equidistant', (0.1, 0.0, 0.0, 0.0))
    settings = parse_settings(orbslam3_settings(fish, fps=30))
    assert settings['Camera.type'] == 'KannalaBrandt8'
    assert settings['Camera1.k4'] == 0.0


def _valid() -> dict:
    return parse_settings(orbslam3_settings(BOSON, fps=30))


@pytest.mark.parametrize(
    ('key', 'value', 'message'),
    [
        ('Camera1.fx', 450, r'Camera1\.fx is 450 \(int\); ORB-SLAM3 requires a real'),
        ('Camera.fps', 30.0, r'Camera\.fps is 30\.0 \(real\); ORB-SLAM3 requires an integer'),
        ('ORBextractor.nFeatures', 1000.0, 'requires an integer'),
        ('Camera.type', 'Pinhole', 'expected one of PinHole'),
        ('File.version', None, 'File.version'),
        ('Camera1.fx', -5.0, 'must be positive'),
        ('ORBextractor.scaleFactor', 1.0, 'greater than 1'),
        ('ORBextractor.minThFAST', 25, 'at most ORBextractor.iniThFAST'),
        ('ORBextractor.nFeatures', 400, 'more than 500 features'),
        ('Camera.RGB', 2, '0 \\(BGR\\) or 1'),
        ('RGBD.DepthMapFactor', 0.0, 'must be positive'),
    ],
)
def test_a_value_orbslam3_would_exit_on_is_named(key: str, value: object, message: str) -> None:
    settings = _valid()
    if value is None:
        del settings[key]
    else:
        settings[key] = value
    with pytest.raises(InputError, match=message):
        validate_settings(settings, image_size=None, source='seq/orbslam3.yaml')


@pytest.mark.parametrize('key', ['Viewer.PointSize', 'Stereo.b', 'Camera.height', 'Camera1.p2'])
def test_a_missing_required_key_is_named(key: str) -> None:
    settings = _valid()
    del settings[key]
    with pytest.raises(InputError, match=rf'{key} is missing'):
        validate_settings(settings, image_size=None)


def test_monocular_settings_need_no_rgbd_keys() -> None:
    settings = _valid()
    for key in ('Stereo.b', 'Stereo.ThDepth', 'RGBD.DepthMapFactor'):
        del settings[key]
    settings['ORBextractor.nFeatures'] = 300
    validate_settings(settings, image_size=None, rgbd=False)


def test_an_image_size_mismatch_is_caught() -> None:
    with pytest.raises(InputError, match='are 640x512 but the images are 320x256'):
        validate_settings(_valid(), image_size=(320, 256))


def test_load_settings_reads_files_and_names_them(tmp_path: Path) -> None:
    path = tmp_path / 'orbslam3.yaml'
    path.write_text(orbslam3_settings(TINY, fps=9))
    assert load_settings(path)['Camera.width'] == 160
    path.write_text('%YAML:1.0\nCamera1.fx: [unclosed\n')
    with pytest.raises(
        InputError, match=r'orbslam3\.yaml: not valid OpenCV YAML \(\(2\): Missing , between'
    ):
        load_settings(path)
    path.write_text('Camera1.fx: 1.0\n')
    with pytest.raises(InputError, match=r'%YAML:1\.0'):
        load_settings(path)
    with pytest.raises(InputError, match='cannot read'):
        load_settings(tmp_path / 'missing.yaml')


def test_a_matrix_survives_a_round_trip() -> None:
    settings = _valid()
    settings['Stereo.T_c1_c2'] = np.eye(4)
    back = parse_settings(dump_settings(settings))
    np.testing.assert_array_equal(back['Stereo.T_c1_c2'], np.eye(4))
    with pytest.raises(InputError, match='matrix'):
        apply_overrides(settings, ['Stereo.T_c1_c2=1'])


def test_overrides_keep_the_types_orbslam3_needs() -> None:
    text = orbslam3_settings(TINY, fps=9, new_size=None)
    out = apply_overrides(
        text,
        [
            'ORBextractor.nFeatures=1500',
            'Camera1.fx=450',
            'System.thFarPoints=20',
            'System.SaveAtlasToFile="atlas"',
            'Custom.key=3',
        ],
    )
    assert '# ORB-SLAM3 settings (v1.0 format) written by thermbench.' in out  # comments kept
    settings = parse_settings(out)
    assert settings['ORBextractor.nFeatures'] == 1500
    assert settings['Camera1.fx'] == 450.0
    assert type(settings['Camera1.fx']) is float
    assert type(settings['System.thFarPoints']) is float
    assert settings['System.SaveAtlasToFile'] == 'atlas'
    assert settings['Custom.key'] == 3
    assert [line for line in out.splitlines() if line.startswith('Camera1.fx')] == [
        'Camera1.fx: 450.0'
    ]
    validate_settings(settings, image_size=(160, 128))

    as_dict = apply_overrides(parse_settings(text), ['Stereo.ThDepth=35'])
    assert as_dict['Stereo.ThDepth'] == 35.0
    assert type(as_dict['Stereo.ThDepth']) is float


@pytest.mark.parametrize(
    ('override', 'message'),
    [
        ('ORBextractor.nFeatures=1500.5', 'must be an integer'),
        ('Camera1.fx=fast', 'must be a finite real'),
        ('Camera1.fx=nan', 'must be a finite real'),
        ('ORBextractor.nFeatures', 'expected KEY=VALUE'),
        ('=3', 'expected KEY=VALUE'),
    ],
)
def test_a_bad_override_is_refused(override: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        apply_overrides(orbslam3_settings(TINY, fps=9), [override])


@pytest.fixture(scope='module')
def orbslam3_inputs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A small vocabulary and the settings generated for the frames the child tracks."""
    root = tmp_path_factory.mktemp('orbslam3')
    training = thermal_frames((320, 256), n=8, t0=0.3, dt=0.8)
    vocab = root / 'voc.txt'
    write_vocabulary(build_vocabulary(orb_descriptors(training.images), k=10, levels=2), vocab)
    settings = root / 'orbslam3.yaml'
    settings.write_text(orbslam3_settings(training.camera, fps=30))
    return vocab, settings


@needs_orbslam3
def test_generated_settings_load_in_the_real_orbslam3(
    orbslam3_inputs: tuple[Path, Path], tmp_path: Path
) -> None:
    vocab, settings = orbslam3_inputs
    result = run_orbslam3(vocab, settings, thermal_frames((320, 256), n=2), tmp_path)
    assert result.returncode == 0, result.output[-2000:]
    assert 'parameter must be' not in result.output
    assert result.report is not None
    assert [s for s, _ in result.report['states']] == ['OK', 'OK']


@needs_orbslam3
def test_the_real_orbslam3_exits_on_an_integer_focal_length_and_so_does_validation(
    orbslam3_inputs: tuple[Path, Path], tmp_path: Path
) -> None:
    vocab, settings = orbslam3_inputs
    bad = tmp_path / 'bad.yaml'
    text = settings.read_text()
    fx = parse_settings(text)['Camera1.fx']
    bad.write_text(text.replace(f'Camera1.fx: {fx!r}', 'Camera1.fx: 450'))
    with pytest.raises(InputError, match=r'Camera1\.fx is 450 '):
        validate_settings(load_settings(bad), image_size=None)
    result = run_orbslam3(vocab, bad, thermal_frames((320, 256), n=1), tmp_path / 'run')
    assert result.returncode == 255  # exit(-1)
    assert 'Camera1.fx parameter must be a real number' in result.output
    assert result.report is None


@needs_orbslam3
@pytest.mark.parametrize(('new_size', 'initialises'), [('auto', True), (None, False)])
def test_small_frames_initialise_rgbd_only_when_upscaled(
    orbslam3_inputs: tuple[Path, Path],
    tmp_path: Path,
    new_size: Literal['auto'] | None,
    initialises: bool,
) -> None:
    vocab, _ = orbslam3_inputs
    frames = thermal_frames((160, 128), n=2)
    settings = tmp_path / 'orbslam3.yaml'
    settings.write_text(orbslam3_settings(frames.camera, fps=30, new_size=new_size))
    result = run_orbslam3(vocab, settings, frames, tmp_path / 'run')
    assert result.returncode == 0, result.output[-2000:]
    assert result.report is not None
    first = result.report['states'][0][0]
    assert (first == 'OK') is initialises  # fewer than 500 features at 160x128
