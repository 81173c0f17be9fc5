"""What the scene tests share: the scenes folder and its files."""

from references import ROOT


SCENES = ROOT / 'scenes'
