description: Stitch the bundled sample by name, then by its path (a second stitch of the same rig is a store hit).
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: background_stitching}]}
      - tool: stitch_surround_view
        args: {rig: street, method: auto}
    expect:
      executed: [stitch_surround_view]
      rig: street
      artifacts: [panorama, composite]
      reply: [stitched, "6 cameras"]
      error: false
  - user: stitch the surround view from samples/street/rig.json
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: background_stitching}]}
      - tool: stitch_surround_view
        args: {rig: samples/street/rig.json}
    expect:
      executed: [stitch_surround_view]
      scene_unchanged: true
      rig: street
