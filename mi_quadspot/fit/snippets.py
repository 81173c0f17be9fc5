"""A fit as a ready ``<emitter type="quadspot">`` XML snippet: its defining angles written with as many digits as it takes to load."""

import numpy as np

from .. import profiles

__all__ = ['emitter_xml', 'snippet_angles']


def snippet_angles(profile, fit):
    """The defining angles of a fit as :func:`emitter_xml` writes them, as floats.

    Parameter ``profile`` (str), ``fit`` (dict): as for :func:`emitter_xml`.
    Returns → ``{name: float}``: what a scene loading the snippet gets (float32, as the emitter stores it).
    """
    return {n: float(np.float32(text)) for n, text in _snippet_texts(profile, fit).items()}


def _snippet_texts(profile, fit):
    """The defining angles as text: 6 significant digits, or more where 6 would round a fit
    on a profile's limit (smoothstep's field angle at most 1.27 times its beam angle) across it."""
    names = profiles.profile_class(profile).defining_angles()
    for digits in (6, 8, 10, 12, 17):
        texts = {n: f'{fit[n]:.{digits}g}' for n in names}
        try:  # as the emitter checks them: in the float32 it stores them in
            profiles.check_parameters(profile, **{n: float(np.float32(t)) for n, t in texts.items()})
            return texts
        except profiles.ProfileError:
            continue
    return {n: f'{fit[n]:.6g}' for n in names}  # invalid at every precision: fit_profiles drops it


def emitter_xml(profile, fit, intensity=None, emitter_id=None):
    """A ready ``<emitter type="quadspot">`` snippet for a fit of :func:`fit_profiles`.

    Parameter ``profile`` (str): the fitted profile's name.
    Parameter ``fit`` (dict): its entry of ``fit_profiles(...)["fits"]``.
    Parameter ``intensity`` (float): optional radiant intensity on the axis (W/sr).

    The profile is written by its defining angles (the fitted values, full degrees), with 6
    significant digits or as many more as it takes for the snippet to load.
    """
    attributes = f' id="{emitter_id}"' if emitter_id else ''
    lines = [f'<emitter type="quadspot"{attributes}>', f'    <string name="profile" value="{profile}"/>']
    lines += [f'    <float name="{n}" value="{text}"/>' for n, text in _snippet_texts(profile, fit).items()]
    if intensity is not None:
        lines.append(f'    <rgb name="intensity" value="{float(intensity):.6g}"/>')
    lines.append('</emitter>')
    return '\n'.join(lines)
