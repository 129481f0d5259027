# python -m caveat.dagger [policy=caveat-small] [rounds=2] [betas=[0.5,0.25]] [dataset=small]
#     [base_data=[data/demos/small]] [workers=2] [runner=ray] [train_preset=cpu] ['train_args=[...]']
# DAgger rounds (caveat/dagger/rounds.py, docs/policy.md): the policy flies fresh layouts of the dataset's
# families, the FUEL-style expert labels every state, the policy is fine-tuned on the aggregate.
defaults:
  - dagger_schema
  - sensors: default
  - flight: demo
  - coverage: default
  - dataset: small
  - _self_
  - task: exploration
  - optional task_collect: ${task}
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled

sensors:
  camera:
    width: 160
    height: 100

hydra:
  run:
    dir: .
  output_subdir: null
