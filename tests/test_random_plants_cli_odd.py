"""The odd draws of tests/test_random_plants_cli.py (see there), in a file of their own so
that the two halves run on two workers."""

import pytest

from test_random_plants_cli import DRAWS, check_draw


@pytest.mark.slow
@pytest.mark.parametrize("i", range(1, DRAWS, 2))
def test_a_random_stable_plant_designs_or_names_its_limit(i, tmp_path):
    check_draw(i, tmp_path)
