"""The README's parameter tables are the nodes' own tables (vm_msgs_py.params), not a copy that drifts."""

from __future__ import annotations

from conftest import CONFIG, REPO


def test_the_readme_shows_the_controllers_and_the_base_mocks_parameter_tables():
    from vm_control.method.scenario import load_scenario
    from vm_control.nodes.controller_setup import parameters
    from vm_fri_mock.base_mock_node import PARAMETERS
    from vm_msgs_py.params import markdown_table

    readme = (REPO / 'README.md').read_text()
    controller = markdown_table(parameters(load_scenario(CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml')))
    assert controller in readme
    assert markdown_table(PARAMETERS) in readme
