"""What the fitting tests share: the synthetic scene and its known parameters."""


SCENE_XML = """<scene version="3.0.0">
    <integrator type="prb"><integer name="max_depth" value="2"/></integrator>
    <sensor type="perspective">
        <float name="fov" value="60"/>
        <transform name="to_world"><lookat origin="0,0,4" target="0,0,0" up="0,1,0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="4"/></sampler>
        <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="32"/>
            <rfilter type="box"/></film>
    </sensor>
    <shape type="rectangle">
        <transform name="to_world"><scale value="3"/></transform>
        <bsdf type="diffuse"/>
    </shape>
    <emitter type="quadspot" id="light">
        <string name="profile" value="soft"/>
        <float name="field_angle" value="$field"/>
        <rgb name="intensity" value="5"/>
        <transform name="to_world"><lookat origin="0.3,0.2,2.5" target="-0.2,0.1,0" up="0,1,0"/></transform>
    </emitter>
</scene>
"""
