description: Hide a partner from the picture and draw it again (it stays in the scene, nothing about it is lost), move one to a new place and turn it round.
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: load the sample partners
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose}]}
      - {tool: load_partners_file, args: {file: street-partners}}
    expect:
      partner_ids: ["1", "2", "3", "4", "5"]
  - user: hide car 2
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: foreground_rendering, partner_id: "2"}]}
      - {tool: set_render_style, args: {partner_id: "2", shown: false}}
    expect:
      executed: [set_render_style]
      partner_ids: ["1", "2", "3", "4", "5"]
      partners: {"2": {shown: false, boxed: true, marked: true}}
      artifacts: [composite]
      reply: [hidden from the picture]
  - user: show car 2 again
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: foreground_rendering, partner_id: "2"}]}
      - {tool: set_render_style, args: {partner_id: "2", shown: true}}
    expect:
      executed: [set_render_style]
      partners: {"2": {shown: true, boxed: true}}
      reply: [drawn in the picture again]
  - user: move car 3 to 20 m ahead and 3 m to the left
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "3"}]}
      - {tool: place_partner_relative, args: {partner_id: "3", ahead_m: 20, left_m: 3}}
    expect:
      executed: [place_partner_relative, measure_box]
      partners: {"3": {ego_xyz: [20.0, 3.0, 0.0], boxed: true, category: hatchback}}
      reply: [moved]
  - user: turn it around
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "3"}]}
      - {tool: turn_partner, args: {partner_id: "3", by_deg: 180}}
    expect:
      executed: [turn_partner, measure_box]
      partners: {"3": {heading_deg: 277.250742, ego_xyz: [20.0, 3.0, 0.0], boxed: true}}
      reply: [turned car 3]
