"""A recorded run as arrays (``run_data``, read from a bag by ``run_data_bag``) and its physical
scores, every sample against what was commanded: ``grasp_metrics``, ``hold_metrics``, ``task_response``."""
