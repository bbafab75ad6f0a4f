description: A question asked back survives a restart; the answer after the restart resumes the same turn.
checkpointer: sqlite
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: load partners from samples/street/partners.json
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}]}}
      - {tool: load_partners_file, args: {file: samples/street/partners.json}}
  - user: show the van through the building
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: view_change, partner_id: "1"}, {agent: foreground_rendering, partner_id: "1"}]}}
      - {tool: compute_view, args: {partner_id: "1"}}
      - {tool: set_render_style, args: {partner_id: "1", see_through: true}}
    expect:
      partners: {"1": {see_through: true}}
  - user: make the silver one white
    calls:
      - tool: ask_user
        args: {question: "~which partner", options: ["car 2 (silver truck)", "car 3 (silver hatchback)", "car 5 (silver suv)"]}
    expect:
      interrupt: [car 2, car 3, car 5]
  - restart: true
  - resume: the hatchback
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: asset_management, partner_id: "3"}]}}
      - {tool: set_colour, args: {partner_id: "3", colour: white}}
    expect:
      executed: [set_colour]
      partners: {"3": {color: white}, "2": {color: silver}, "1": {see_through: true}}
