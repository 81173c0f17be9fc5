"""What the dual-profile tests share: the paper's Fresnel example."""


FRESNEL = {'beam_angle': 7.0, 'field_angle': 15.0}
