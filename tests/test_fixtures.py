"""Tests of mi_quadspot.fixtures and the emitter's ``fixture`` parameter.

References: the documented preset table (each figure written literally
below, as it appears in the README's fixture table), and the paper's closed
forms for the angle the one-angle profiles cannot match (eqs. 8, 9 for soft
set by field angle, 10, 11 by beam angle, 15, 16 for hard), taken from
``references.py``.
"""

import math

import mitsuba as mi
import pytest

from mi_quadspot import fixtures, profiles
from references import half_cos, paper_hard_delta, paper_hard_tau_from_field, paper_soft_delta, paper_soft_sigma, paper_soft_tau_from_beam, paper_soft_tau_from_field

#: The documented presets: name -> (profile, given angle name, full angle in degrees).
DOCUMENTED = {
    'source4_19': ('hard', 'field_angle', 19.0),
    'source4_26': ('hard', 'field_angle', 26.0),
    'source4_36': ('hard', 'field_angle', 36.0),
    'source4_50': ('hard', 'field_angle', 50.0),
    'fresnel_spot': ('soft', 'field_angle', 15.0),
    'fresnel_flood': ('soft', 'field_angle', 60.0),
    'par64_cp60': ('soft', 'beam_angle', 12.0),
    'par64_cp61': ('soft', 'beam_angle', 14.0),
    'par64_cp62': ('soft', 'beam_angle', 24.0),
    'followspot': ('hard', 'field_angle', 10.0),
}


def full_angle(cosine_of_half):
    return 2 * math.degrees(math.acos(cosine_of_half))


def paper_other_angle(profile, given, angle):
    """The angle the paper derives from the given one: (name, full angle in degrees)."""
    if profile == 'soft' and given == 'field_angle':
        return 'beam_angle', full_angle(paper_soft_delta(paper_soft_tau_from_field(half_cos(angle))))
    if profile == 'soft' and given == 'beam_angle':
        return 'field_angle', full_angle(paper_soft_sigma(paper_soft_tau_from_beam(half_cos(angle))))
    if profile == 'hard' and given == 'field_angle':
        return 'beam_angle', full_angle(paper_hard_delta(paper_hard_tau_from_field(half_cos(angle))))
    raise AssertionError(f'no reference for {profile} set by {given}')


def load_emitter(**params):
    """A ``quadspot`` loaded from XML with the given parameters (strings for ``fixture``/``profile``)."""
    lines = []
    for name, value in params.items():
        kind = 'string' if isinstance(value, str) else 'float'
        lines.append(f'<{kind} name="{name}" value="{value}"/>')
    xml = ('<scene version="3.0.0"><emitter type="quadspot">' + ''.join(lines)
           + '</emitter></scene>')
    return mi.load_string(xml).emitters()[0]


def test_table_is_the_documented_one():
    """The preset table holds exactly the documented presets with their profiles, angles and a source.

    Reference: the README's fixture table, written literally in DOCUMENTED.
    """
    assert set(fixtures.FIXTURES) == set(DOCUMENTED), sorted(set(fixtures.FIXTURES) ^ set(DOCUMENTED))
    for name, (profile, given, angle) in DOCUMENTED.items():
        preset = fixtures.FIXTURES[name]
        assert preset['profile'] == profile, (name, preset)
        assert preset[given] == angle, (name, preset)
        assert len(preset['source']) > 40, (name, preset['source'])


@pytest.mark.parametrize('name', sorted(DOCUMENTED))
def test_emitter_preset_angles(variant_llvm, name):
    """A scene's ``fixture`` gives the documented angle exactly and the other one from the paper.

    Reference: DOCUMENTED; the paper's eqs. 8-11, 15, 16 for the derived angle.
    """
    profile, given, angle = DOCUMENTED[name]
    emitter = load_emitter(fixture=name)
    info = emitter.profile().describe()
    assert emitter.m_profile == profile, (name, emitter.m_profile)
    assert abs(info[given] - angle) < 1e-3, (name, given, info[given], angle)
    other, expected = paper_other_angle(profile, given, angle)
    assert abs(info[other] - expected) < 1e-3, (name, other, info[other], expected)


def test_explicit_parameters_override(variant_llvm):
    """Explicit angles and profile replace the preset's.

    Reference: the override rule of the emitter's documentation; angles
    written literally; the paper's eq. 9 for the soft beam angle.
    """
    # An explicit field angle replaces the preset's (source4_26: hard, 26).
    info = load_emitter(fixture='source4_26', field_angle=30.0).profile().describe()
    assert (info['profile'], round(info['field_angle'], 4)) == ('hard', 30.0), info
    # An explicit beam angle drops the preset's field angle (soft takes one angle).
    info = load_emitter(fixture='fresnel_spot', beam_angle=8.0).profile().describe()
    assert abs(info['beam_angle'] - 8.0) < 1e-4 and info['field_angle'] > 8.0, info
    # An explicit profile keeps the preset's field angle.
    info = load_emitter(fixture='source4_26', profile='soft').profile().describe()
    expected_beam = full_angle(paper_soft_delta(paper_soft_tau_from_field(half_cos(26.0))))
    assert info['profile'] == 'soft' and abs(info['field_angle'] - 26.0) < 1e-3, info
    assert abs(info['beam_angle'] - expected_beam) < 1e-3, (info, expected_beam)
    # A cutoff is added to the preset's angles.
    info = load_emitter(fixture='source4_26', profile='soft', cutoff_angle=28.0).profile().describe()
    assert abs(info['cutoff_angle'] - 28.0) < 1e-3 and abs(info['field_angle'] - 26.0) < 1e-3, info


def test_unknown_fixture_lists_known_ones(variant_llvm):
    """An unknown preset is a ProfileError naming it and listing the known ones (also through XML).

    Reference: the documented names.
    """
    with pytest.raises(profiles.ProfileError) as error:
        fixtures.resolve('source5_26')
    message = str(error.value)
    assert 'source5_26' in message and all(name in message for name in DOCUMENTED), message
    with pytest.raises(RuntimeError, match='unknown fixture'):
        load_emitter(fixture='par65')


def test_incompatible_override_is_an_error(variant_llvm):
    """A two-angle profile over a one-angle preset says which angle is missing.

    Reference: check_parameters' rule that smoothstep needs both angles.
    """
    with pytest.raises(RuntimeError, match='needs both beam_angle and field_angle'):
        load_emitter(fixture='source4_19', profile='smoothstep')
    # ... and giving both angles makes it valid.
    info = load_emitter(fixture='source4_19', profile='smoothstep', beam_angle=15.0,
                        field_angle=19.0).profile().describe()
    assert abs(info['beam_angle'] - 15.0) < 1e-3 and abs(info['field_angle'] - 19.0) < 1e-3, info


def test_describe_matches_emitter(variant_llvm):
    """``fixtures.describe`` gives the same angles as the emitter built from the preset, plus the source.

    Reference: the emitter loaded through XML (a separate path through resolve and make_profile).
    """
    for name in DOCUMENTED:
        described = fixtures.describe(name)
        info = load_emitter(fixture=name).profile().describe()
        for key in ('beam_angle', 'field_angle', 'cutoff_angle', 'flux'):
            assert abs(described[key] - info[key]) <= 1e-5 * max(1.0, abs(info[key])), (name, key)
        assert described['source'] == fixtures.FIXTURES[name]['source']
