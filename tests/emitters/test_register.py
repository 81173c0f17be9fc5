"""Registration of the emitters (mi_quadspot.emitters): the libLLVM check.

Reference: Dr.Jit's own LLVM version.
"""

import drjit as dr
import pytest


def test_check_llvm(variant_llvm, monkeypatch):
    """Reference: MITSUBA_NOTES: Dr.Jit 1.5 aborts on libLLVM 15; the check must stop it first, with the fix."""
    import mi_quadspot
    assert tuple(dr.detail.llvm_version()) >= (16, 0, 0)
    mi_quadspot.check_llvm('llvm_ad_rgb')   # the real one passes
    mi_quadspot.check_llvm('scalar_rgb')    # scalar variants do not need libLLVM
    monkeypatch.setattr(dr.detail, 'llvm_version', lambda: (15, 0, 7))
    with pytest.raises(mi_quadspot.LLVMVersionError) as info:
        mi_quadspot.check_llvm('llvm_ad_rgb')
    message = str(info.value)
    assert 'apt-get install libllvm19' in message and '15.0.7' in message, message
