<ParameterList name="FracH2">
  <ParameterList name="Discretization">
    <Parameter name="Alhpa" type="double" value="1.5"/>
  </ParameterList>
</ParameterList>
