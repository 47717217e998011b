"""ament_pep257 (docstring conventions) over the package and its tests."""

import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    main = pytest.importorskip('ament_pep257.main').main
    rc = main(argv=['vdc_mm_control', 'test', 'benchmarks', 'launch'])
    assert rc == 0, 'Found code style errors / warnings'
