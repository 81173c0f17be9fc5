"""Presets for common stage luminaires: each a profile plus full angles in degrees, with its source.

A scene picks one with ``<string name="fixture" value="source4_26"/>``; any
angle given next to it (``beam_angle``, ``field_angle``, ``exponent``)
replaces the preset's angles, ``profile`` replaces its profile and
``cutoff_angle`` is added.  :func:`resolve` does that merge, in one place for
the emitter, the CLI and the tests.

The one-angle profiles (``soft``, ``hard``) can match only one of the beam and
field angles; each preset gives the one its family is quoted by (the field
angle for ellipsoidals, Fresnels and follow spots, which are named by it; the
beam angle for PAR lamps) and the other follows from the profile
(``make_profile(...).describe()``).

The figures are typical values for well-known families, not photometric
measurements of one unit; the ``source`` string of each preset says what it is
based on and which figures are nominal.  For a measured luminaire, load its
IES file instead.
"""

from . import profiles

__all__ = ['FIXTURES', 'resolve', 'describe']

#: Preset name -> ``profile``, full angles in degrees and ``source``.
FIXTURES = {
    # Ellipsoidal ("profile") spots: a gate imaged by a lens, so a hard edge.
    'source4_19': dict(
        profile='hard', field_angle=19.0,
        source="ETC Source Four ellipsoidal, 19 degree lens tube: the nominal field angle "
               "in the product name; the beam angle is the hard profile's, not ETC's figure"),
    'source4_26': dict(
        profile='hard', field_angle=26.0,
        source="ETC Source Four ellipsoidal, 26 degree lens tube: nominal field angle; "
               "beam angle derived from the hard profile"),
    'source4_36': dict(
        profile='hard', field_angle=36.0,
        source="ETC Source Four ellipsoidal, 36 degree lens tube: nominal field angle; "
               "beam angle derived from the hard profile"),
    'source4_50': dict(
        profile='hard', field_angle=50.0,
        source="ETC Source Four ellipsoidal, 50 degree lens tube: nominal field angle; "
               "beam angle derived from the hard profile"),
    # Fresnels: soft edged (the paper: 'The Fresnel spotlight ... produces only soft edges').
    'fresnel_spot': dict(
        profile='soft', field_angle=15.0,
        source="150 mm (6 inch) theatre Fresnel at full spot: the paper's Discussion "
               "('a typical Fresnel spotlight can have field angle of 15 degrees'); the "
               "soft profile then has a 9.8 degree beam, where the paper quotes 7 for a "
               "typical unit"),
    'fresnel_flood': dict(
        profile='soft', field_angle=60.0,
        source="150 mm (6 inch) theatre Fresnel at full flood: a typical field angle of "
               "about 60 degrees for that lens size (typical, not one product's datasheet)"),
    # PAR64 lamps: soft, oval beams, approximated as round at the quoted (long-axis) beam angle.
    'par64_cp60': dict(
        profile='soft', beam_angle=12.0,
        source="PAR64 CP60 very narrow spot (VNSP) lamp: beam angle about 12 degrees, the "
               "long axis of its oval beam, as in common stage-lighting guides "
               "(e.g. onstagelighting.co.uk, 'PAR 64 bulbs'); round approximation"),
    'par64_cp61': dict(
        profile='soft', beam_angle=14.0,
        source="PAR64 CP61 narrow spot (NSP) lamp: beam angle about 14 degrees (long axis; "
               "same guide); round approximation"),
    'par64_cp62': dict(
        profile='soft', beam_angle=24.0,
        source="PAR64 CP62 medium flood (MFL) lamp: beam about 11 x 24 degrees (oval; "
               "typical catalogue figure), modelled round at the long axis, 24 degrees"),
    # Follow spot: a hard, narrow beam ('some spotlights have very hard edges ...
    # sometimes called a follow spot', the paper's Stage Lighting section).
    'followspot': dict(
        profile='hard', field_angle=10.0,
        source="long-throw follow spot near the narrow end of its zoom (zoom ranges of "
               "roughly 5 to 15 degrees field are usual; a typical figure, not one "
               "product's datasheet)"),
}


def resolve(fixture, profile=None, angles=None):
    """Merge the preset ``fixture`` with explicit parameters; returns ``(profile, angles)``.

    Parameter ``fixture`` (str): a key of :data:`FIXTURES`.
    Parameter ``profile`` (str or None): an explicit profile, replacing the preset's.
    Parameter ``angles`` (dict): explicit ``beam_angle``/``field_angle``/
    ``exponent``/``cutoff_angle`` (full angles, degrees).  If any of the
    first three is given, all of the preset's angles are dropped; otherwise
    the preset's are kept (only its ``field_angle``, when the chosen profile
    takes one angle and the preset gives two).

    Raises ProfileError for an unknown fixture, listing the known ones.
    """
    if fixture not in FIXTURES:
        raise profiles.ProfileError(
            f"unknown fixture {fixture!r}; choose one of {', '.join(FIXTURES)}")
    angles = dict(angles or {})
    preset = FIXTURES[fixture]
    profile = profile if profile is not None else preset['profile']
    if profile == 'measured':
        raise profiles.ProfileError(
            f"fixture {fixture!r} is a preset of an analytic profile and angles; profile 'measured' "
            f"takes its distribution from a photometric file (filename): remove fixture or profile")
    cls = profiles.profile_class(profile)
    if not any(name in angles for name in profiles.SHAPE_PARAMETERS):
        preset_angles = {name: preset[name] for name in cls.takes if name in preset}
        if cls.takes_how == 'one' and len(preset_angles) > 1:
            preset_angles = {name: preset_angles[name] for name in cls.defining_angles()}
        angles.update(preset_angles)
    return profile, angles


def describe(fixture):
    """The preset's derived profile summary (``profiles.Profile.describe``) plus its ``source``."""
    profile, angles = resolve(fixture)
    info = profiles.make_profile(profile, **angles).describe()
    info['fixture'] = fixture
    info['source'] = FIXTURES[fixture]['source']
    return info
