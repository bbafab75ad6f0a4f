description: An LLM that does not answer in time fails the turn with a reason; the next turn works.
models: [fake]
context: {llm_timeout_s: 0.3}
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {sleep: 1.0}
    expect:
      error: true
      error_contains: [did not answer, "0.3 s"]
      scene_unchanged: true
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {sleep: 1.0}
    expect:
      error: true
      error_contains: [background stitching model]
      scene_unchanged: true
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
    expect:
      executed: [stitch_surround_view]
      rig: street
