<?xml version="1.0" encoding="utf-8"?>
<!-- A hazy stage: the whole set, camera included, inside a box of homogeneous
     participating medium, so the beams of the spots show (quadvolpath: distances sampled toward the beams).
     max_depth 2: single scattering, so only the beams glow.
     quadspot render scenes/haze.xml -o out/haze.exr -->
<scene version="3.0.0">
    <default name="spp" value="512"/>
    <default name="resx" value="480"/>
    <default name="resy" value="270"/>
    <default name="sigma_t" value="0.12"/>
    <default name="max_depth" value="2"/>

    <integrator type="quadvolpath">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <medium type="homogeneous" id="haze">
        <float name="sigma_t" value="$sigma_t"/>
        <rgb name="albedo" value="0.9"/>
        <phase type="hg">
            <float name="g" value="0.4"/>
        </phase>
    </medium>

    <sensor type="perspective">
        <float name="fov" value="45"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, -8, 2.2" target="0, 1, 1.8" up="0, 0, 1"/>
        </transform>
        <ref name="medium" id="haze"/>
        <!-- stratified pixel positions: the lamps' glow and the thin beams are the pixel integral's noise -->
        <sampler type="multijitter">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>

    <!-- The haze: a box with a null boundary, around everything. -->
    <shape type="cube">
        <transform name="to_world">
            <scale x="8" y="10" z="5"/>
            <translate z="4.9"/>
        </transform>
        <bsdf type="null"/>
        <ref name="interior" id="haze"/>
    </shape>

    <!-- Three narrow spots from the grid converging on the actor, a follow spot from the front. -->
    <emitter type="quadspot" id="par_left">
        <string name="fixture" value="par64_cp60"/>
        <rgb name="intensity" value="400, 120, 60"/>
        <transform name="to_world">
            <lookat origin="-3, 2.5, 7" target="0, 0.5, 0" up="0, 0, 1"/>
        </transform>
    </emitter>
    <emitter type="quadspot" id="par_centre">
        <string name="fixture" value="par64_cp60"/>
        <rgb name="intensity" value="120, 200, 400"/>
        <transform name="to_world">
            <lookat origin="0, 3, 7.5" target="0, 0.5, 0" up="0, 0, 1"/>
        </transform>
    </emitter>
    <emitter type="quadspot" id="par_right">
        <string name="fixture" value="par64_cp60"/>
        <rgb name="intensity" value="400, 120, 60"/>
        <transform name="to_world">
            <lookat origin="3, 2.5, 7" target="0, 0.5, 0" up="0, 0, 1"/>
        </transform>
    </emitter>
    <emitter type="quadspot" id="follow">
        <string name="fixture" value="followspot"/>
        <rgb name="intensity" value="500, 480, 440"/>
        <transform name="to_world">
            <lookat origin="-1.5, -7.5, 5" target="0, 0.5, 1.0" up="0, 0, 1"/>
        </transform>
    </emitter>

    <shape type="rectangle">
        <transform name="to_world">
            <scale x="6" y="4"/>
            <translate y="1"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.2, 0.17, 0.14"/>
        </bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world">
            <scale x="6" y="3"/>
            <rotate x="1" angle="90"/>
            <translate y="5" z="3"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.3"/>
        </bsdf>
    </shape>
    <shape type="cylinder">
        <point name="p0" x="0" y="0.5" z="0"/>
        <point name="p1" x="0" y="0.5" z="1.5"/>
        <float name="radius" value="0.22"/>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.6, 0.6, 0.6"/>
        </bsdf>
    </shape>
    <shape type="disk"> <!-- the cylinder's top cap (Mitsuba's cylinder is open) -->
        <transform name="to_world">
            <scale value="0.22"/>
            <translate x="0" y="0.5" z="1.5"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.6, 0.6, 0.6"/>
        </bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="0" y="0.5" z="1.63"/>
        <float name="radius" value="0.15"/>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.7, 0.5, 0.4"/>
        </bsdf>
    </shape>
</scene>
