description: Files outside the allow-list (bundled samples and files passed on the command line) are refused by the tools.
turns:
  - user: Stitch the surround view from /tmp/elsewhere/rig.json
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: /tmp/elsewhere/rig.json}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [not one this session may use, street]
      scene_unchanged: true
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: load partners from ../../etc/passwd
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}]}}
      - {tool: load_partners_file, args: {file: ../../etc/passwd}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [not one this session may use]
      scene_unchanged: true
  - user: load partners from samples/street/rig.json
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}]}}
      - {tool: load_partners_file, args: {file: samples/street/rig.json}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [partners file]
      scene_unchanged: true
