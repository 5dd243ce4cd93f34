"""The research around the product: the paper's Table 1 reproduced (runs, records, shipping the
best), ablations, checkpoints flown with other flight options, the TorchRL peers, in-process
probes, episode pictures and the results page written from the records in ``results/``; and
the protocol document's worked example, captured from real servers, and its changelog check.
Nothing at run time imports it; ``acs-results`` drives the research, ``python -m
study.protocol_example`` the example.
"""
