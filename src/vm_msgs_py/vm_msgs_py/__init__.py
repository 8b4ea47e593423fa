"""vm's interface layer: topics, conversions, schemas. Imports neither vm_control nor vm_fri_mock."""
