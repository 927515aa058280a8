"""Methods built on the classical expert: residual RL (:mod:`.residual`, its batched
parameter-sharing form :mod:`.residual_vec`), gain tuning (:mod:`.gains`) and behaviour
cloning with DAgger (:mod:`.bc`). Nothing is imported here (torch and SB3 stay lazy).
"""
