description: >
  "make a video of the sequence" goes to the Foreground Rendering agent's video tool
  (chatstitch.rendering.video); it needs a panorama and a time sequence beside the rig: before the
  stitch it says why; after it, the bundled sample's 6-frame sequence becomes an MP4.
requires: [video]
turns:
  - user: make a video of the sequence
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: foreground_rendering, instruction: Make a video of the sequence.}]}
      - {tool: make_video, args: {}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [no surround view]
      scene_unchanged: true
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: load partners from samples/street/partners.json
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}]}}
      - {tool: load_partners_file, args: {file: samples/street/partners.json}}
  - user: now render a video of it at 10 fps
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: foreground_rendering}]}
      - {tool: make_video, args: {fps: 10}}
    expect:
      error: false
      executed: [make_video]
      artifacts: [video]
      reply: [video]
