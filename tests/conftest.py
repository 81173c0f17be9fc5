"""Shared pytest fixtures: set the Mitsuba variant under test (and register ``quadspot`` in it), or skip."""

import mitsuba as mi
import pytest


def _use_variant(variant):
    if variant not in mi.variants():
        pytest.skip(f'Mitsuba variant {variant!r} is not in this build ({", ".join(mi.variants())})')
    import mi_quadspot  # registers quadspot now and on every later variant change
    try:
        mi.set_variant(variant)
    except mi_quadspot.LLVMVersionError as error:
        pytest.skip(str(error))
    return variant


@pytest.fixture
def variant_llvm():
    """``llvm_ad_rgb`` with ``quadspot`` registered; returns the variant name."""
    return _use_variant('llvm_ad_rgb')


@pytest.fixture
def variant_scalar():
    """``scalar_rgb`` with ``quadspot`` registered; returns the variant name."""
    return _use_variant('scalar_rgb')


@pytest.fixture
def variant(request):
    """The variant named by the test's indirect ``variant`` parameter, with ``quadspot`` registered; or skip."""
    return _use_variant(request.param)
