"""What the bounds tests share: a minimal job."""


def job(**fields):
    return dict({'scene': 'scene.xml', 'looks': [{'name': 'a', 'set': {'key.field_angle': 20}}]}, **fields)
